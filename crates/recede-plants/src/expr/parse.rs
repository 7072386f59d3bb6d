//! Tokens and the Pratt parser that emits postfix instructions directly.

use super::{ExprError, Func1, Func2, Op, Symbol, Symbols, MAX_LEN, MAX_STACK};

#[derive(Debug, Clone, PartialEq)]
enum Tok {
    Num(f64),
    Name(String),
    Plus,
    Minus,
    Star,
    Slash,
    Caret,
    LParen,
    RParen,
    Comma,
    End,
}

fn lex(text: &str) -> Result<Vec<(Tok, usize)>, ExprError> {
    let chars: Vec<char> = text.chars().collect();
    let mut out = Vec::new();
    let mut i = 0;
    while i < chars.len() {
        let c = chars[i];
        let col = i + 1;
        if c.is_whitespace() {
            i += 1;
            continue;
        }
        if c.is_ascii_digit() || (c == '.' && chars.get(i + 1).is_some_and(char::is_ascii_digit)) {
            let start = i;
            while i < chars.len() && (chars[i].is_ascii_digit() || chars[i] == '.') {
                i += 1;
            }
            if i < chars.len() && (chars[i] == 'e' || chars[i] == 'E') {
                let mut j = i + 1;
                if j < chars.len() && (chars[j] == '+' || chars[j] == '-') {
                    j += 1;
                }
                if j < chars.len() && chars[j].is_ascii_digit() {
                    i = j;
                    while i < chars.len() && chars[i].is_ascii_digit() {
                        i += 1;
                    }
                }
            }
            let s: String = chars[start..i].iter().collect();
            let v: f64 = s.parse().map_err(|_| ExprError {
                column: col,
                reason: format!("malformed number `{s}`"),
            })?;
            if !v.is_finite() {
                return Err(ExprError {
                    column: col,
                    reason: format!("number `{s}` is not finite"),
                });
            }
            out.push((Tok::Num(v), col));
            continue;
        }
        if c.is_alphabetic() || c == '_' {
            let start = i;
            while i < chars.len() && (chars[i].is_alphanumeric() || chars[i] == '_') {
                i += 1;
            }
            out.push((Tok::Name(chars[start..i].iter().collect()), col));
            continue;
        }
        let tok = match c {
            '+' => Tok::Plus,
            '-' => Tok::Minus,
            '*' if chars.get(i + 1) == Some(&'*') => {
                i += 1;
                Tok::Caret
            }
            '*' => Tok::Star,
            '/' => Tok::Slash,
            '^' => Tok::Caret,
            '(' => Tok::LParen,
            ')' => Tok::RParen,
            ',' => Tok::Comma,
            other => {
                return Err(ExprError {
                    column: col,
                    reason: format!("unexpected character `{other}`"),
                })
            }
        };
        out.push((tok, col));
        i += 1;
    }
    out.push((Tok::End, chars.len() + 1));
    Ok(out)
}

struct Parser<'a> {
    toks: Vec<(Tok, usize)>,
    pos: usize,
    symbols: &'a dyn Symbols,
    code: Vec<Op>,
    depth: usize,
}

/// Nesting (parentheses, calls, unary operators) allowed before the parser
/// stops: bounds its recursion.
const MAX_NESTING: usize = 2 * MAX_STACK;

impl Parser<'_> {
    fn peek(&self) -> &(Tok, usize) {
        // `lex` ends the list with `End` and `next` never moves past it.
        &self.toks[self.pos.min(self.toks.len() - 1)]
    }

    fn next(&mut self) -> (Tok, usize) {
        let t = self.peek().clone();
        if t.0 != Tok::End {
            self.pos += 1;
        }
        t
    }

    fn err<T>(column: usize, reason: impl Into<String>) -> Result<T, ExprError> {
        Err(ExprError {
            column,
            reason: reason.into(),
        })
    }

    fn expect(&mut self, want: Tok, what: &str) -> Result<(), ExprError> {
        let (t, col) = self.next();
        if t == want {
            Ok(())
        } else {
            Self::err(col, format!("expected {what}, found {}", describe(&t)))
        }
    }

    /// Parses an expression whose operators bind tighter than `min_bp`.
    fn expr(&mut self, min_bp: u8) -> Result<(), ExprError> {
        self.depth += 1;
        if self.depth > MAX_NESTING {
            let col = self.peek().1;
            return Self::err(
                col,
                format!("expression too deeply nested (more than {MAX_NESTING} levels)"),
            );
        }
        self.prefix()?;
        loop {
            let (tok, _) = self.peek().clone();
            let (lbp, rbp, op) = match tok {
                Tok::Plus => (10, 11, Op::Add),
                Tok::Minus => (10, 11, Op::Sub),
                Tok::Star => (20, 21, Op::Mul),
                Tok::Slash => (20, 21, Op::Div),
                // Right-associative, tighter than unary minus (25).
                Tok::Caret => (30, 29, Op::Pow),
                _ => break,
            };
            if lbp < min_bp {
                break;
            }
            self.next();
            self.expr(rbp)?;
            self.code.push(op);
        }
        self.depth -= 1;
        Ok(())
    }

    fn prefix(&mut self) -> Result<(), ExprError> {
        let (tok, col) = self.next();
        match tok {
            Tok::Num(v) => self.code.push(Op::Const(v)),
            Tok::Minus => {
                self.expr(25)?;
                self.code.push(Op::Neg);
            }
            Tok::Plus => self.expr(25)?,
            Tok::LParen => {
                self.expr(0)?;
                self.expect(Tok::RParen, "`)`")?;
            }
            Tok::Name(name) => {
                if self.peek().0 == Tok::LParen {
                    return self.call(&name, col);
                }
                let op = match self.symbols.lookup(&name) {
                    Some(Symbol::State(i)) => Op::State(i),
                    Some(Symbol::Input(i)) => Op::Input(i),
                    Some(Symbol::Const(c)) => Op::Const(c),
                    None if name == "t" => Op::Time,
                    None if name == "pi" => Op::Const(std::f64::consts::PI),
                    None => return Self::err(col, format!("unknown name `{name}`")),
                };
                self.code.push(op);
            }
            other => {
                return Self::err(
                    col,
                    format!(
                        "expected a number, a name or `(`, found {}",
                        describe(&other)
                    ),
                )
            }
        }
        Ok(())
    }

    fn call(&mut self, name: &str, col: usize) -> Result<(), ExprError> {
        let (arity, op) = match name {
            "exp" => (1, Op::Call1(Func1::Exp)),
            "log" | "ln" => (1, Op::Call1(Func1::Log)),
            "sin" => (1, Op::Call1(Func1::Sin)),
            "cos" => (1, Op::Call1(Func1::Cos)),
            "tan" => (1, Op::Call1(Func1::Tan)),
            "sqrt" => (1, Op::Call1(Func1::Sqrt)),
            "abs" => (1, Op::Call1(Func1::Abs)),
            "tanh" => (1, Op::Call1(Func1::Tanh)),
            "pow" => (2, Op::Call2(Func2::Pow)),
            "min" => (2, Op::Call2(Func2::Min)),
            "max" => (2, Op::Call2(Func2::Max)),
            _ => {
                return Self::err(
                    col,
                    format!(
                        "unknown function `{name}` (known: exp, log, sin, cos, tan, sqrt, abs, \
                         tanh, pow, min, max)"
                    ),
                )
            }
        };
        self.expect(Tok::LParen, "`(`")?;
        let mut args = 0usize;
        if self.peek().0 != Tok::RParen {
            loop {
                self.expr(0)?;
                args += 1;
                if self.peek().0 == Tok::Comma {
                    self.next();
                    continue;
                }
                break;
            }
        }
        let close = self.peek().1;
        self.expect(Tok::RParen, "`,` or `)`")?;
        if args != arity {
            let plural = if arity == 1 { "" } else { "s" };
            return Self::err(
                close.min(col + name.chars().count()),
                format!("`{name}` takes {arity} argument{plural}, got {args}"),
            );
        }
        self.code.push(op);
        Ok(())
    }
}

fn describe(t: &Tok) -> String {
    match t {
        Tok::Num(v) => format!("number {v}"),
        Tok::Name(n) => format!("`{n}`"),
        Tok::Plus => "`+`".into(),
        Tok::Minus => "`-`".into(),
        Tok::Star => "`*`".into(),
        Tok::Slash => "`/`".into(),
        Tok::Caret => "`^`".into(),
        Tok::LParen => "`(`".into(),
        Tok::RParen => "`)`".into(),
        Tok::Comma => "`,`".into(),
        Tok::End => "the end of the expression".into(),
    }
}

/// Parses `text` into postfix instructions, resolving names with `symbols`.
///
/// # Errors
/// [`ExprError`] with the 1-based column of the problem.
pub fn parse(text: &str, symbols: &dyn Symbols) -> Result<Vec<Op>, ExprError> {
    let n = text.chars().count();
    if n > MAX_LEN {
        return Err(ExprError {
            column: MAX_LEN + 1,
            reason: format!("expression longer than {MAX_LEN} characters"),
        });
    }
    let toks = lex(text)?;
    let mut p = Parser {
        toks,
        pos: 0,
        symbols,
        code: Vec::new(),
        depth: 0,
    };
    p.expr(0)?;
    let (t, col) = p.next();
    if t != Tok::End {
        return Parser::err(
            col,
            format!("expected an operator or the end, found {}", describe(&t)),
        );
    }
    Ok(p.code)
}
