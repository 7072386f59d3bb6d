//! A small expression compiler for plants written as text (`kind = "ode"`
//! scenarios): `"q/V*(CAf - CA) - k0*exp(-EoR/T)*CA"`.
//!
//! An expression is parsed once (a Pratt parser, [`parse`]) and compiled to a
//! flat postfix instruction list ([`Program`]) in which the names are already
//! resolved: states and inputs become slot reads, parameters become constants.
//! [`Program::eval`] runs the list on a fixed-size stack array, so an
//! evaluation never allocates and is safe to call from several threads.
//!
//! Syntax: numbers (`1`, `2.5`, `1e-3`), names, `+ - * /`, `^` (or `**`,
//! right-associative, binding tighter than unary minus: `-x^2 = -(x^2)`),
//! parentheses, and the functions `exp log sin cos tan sqrt abs tanh` (one
//! argument) and `pow min max` (two). `pi` and `t` (time, s) are predefined.
//!
//! Why not a crate: `exmex` evaluates a working copy of its node list on each
//! call (on the heap beyond 32 nodes), orders variables alphabetically and its
//! parse errors carry no column; `evalexpr` walks a tree of dynamically typed
//! values; `fasteval` has been unmaintained since 2020. The language here is
//! a dozen functions, and errors must point at a column of the TOML string.

mod parse;

use std::fmt;

pub use parse::parse;

/// Deepest evaluation stack a compiled expression may need. Deeper
/// expressions (more than 64 nested pending operands) are rejected at compile
/// time, so the evaluation stack is a plain array.
pub const MAX_STACK: usize = 64;

/// Longest expression accepted (characters): the compiler's work and the
/// instruction list are bounded by it.
pub const MAX_LEN: usize = 10_000;

/// A one-argument function.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Func1 {
    /// `exp`
    Exp,
    /// `log` (natural)
    Log,
    /// `sin`
    Sin,
    /// `cos`
    Cos,
    /// `tan`
    Tan,
    /// `sqrt`
    Sqrt,
    /// `abs`
    Abs,
    /// `tanh`
    Tanh,
}

/// A two-argument function.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Func2 {
    /// `pow(a, b) = a^b`
    Pow,
    /// `min`
    Min,
    /// `max`
    Max,
}

/// One instruction of a compiled expression (postfix order).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Op {
    /// Push a constant (a literal or a parameter).
    Const(f64),
    /// Push state `i`.
    State(usize),
    /// Push input `i`.
    Input(usize),
    /// Push the time.
    Time,
    /// Negate the top.
    Neg,
    /// `a + b`
    Add,
    /// `a - b`
    Sub,
    /// `a * b`
    Mul,
    /// `a / b`
    Div,
    /// `a ^ b`
    Pow,
    /// A function of the top.
    Call1(Func1),
    /// A function of the top two (`f(a, b)`, `b` on top).
    Call2(Func2),
}

/// What a name in an expression refers to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Symbol {
    /// State `i`.
    State(usize),
    /// Input `i`.
    Input(usize),
    /// A constant (a parameter).
    Const(f64),
}

/// The names an expression may use, besides `t` and `pi`.
pub trait Symbols {
    /// What `name` means, or `None` if it is unknown.
    fn lookup(&self, name: &str) -> Option<Symbol>;
}

impl<F: Fn(&str) -> Option<Symbol>> Symbols for F {
    fn lookup(&self, name: &str) -> Option<Symbol> {
        self(name)
    }
}

/// A parse or compile error: what is wrong and at which column (1-based,
/// in characters) of the expression text.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ExprError {
    /// 1-based column of the offending token.
    pub column: usize,
    /// What is wrong.
    pub reason: String,
}

impl fmt::Display for ExprError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "column {}: {}", self.column, self.reason)
    }
}

impl std::error::Error for ExprError {}

/// A compiled expression: a flat postfix instruction list.
#[derive(Debug, Clone, PartialEq)]
pub struct Program {
    code: Vec<Op>,
}

impl Program {
    /// Builds a program from instructions, checking that they leave exactly
    /// one value and never need more than [`MAX_STACK`] slots.
    ///
    /// # Errors
    /// [`ExprError`] (column 1) for an unbalanced or too deep list.
    pub fn new(code: Vec<Op>) -> Result<Self, ExprError> {
        let mut depth = 0usize;
        for op in &code {
            let (pop, push) = match op {
                Op::Const(_) | Op::State(_) | Op::Input(_) | Op::Time => (0, 1),
                Op::Neg | Op::Call1(_) => (1, 1),
                _ => (2, 1),
            };
            if depth < pop {
                return Err(ExprError {
                    column: 1,
                    reason: "instruction list pops an empty stack".into(),
                });
            }
            depth = depth - pop + push;
            if depth > MAX_STACK {
                return Err(ExprError {
                    column: 1,
                    reason: format!(
                        "expression too deeply nested: needs more than {MAX_STACK} pending operands"
                    ),
                });
            }
        }
        if depth != 1 {
            return Err(ExprError {
                column: 1,
                reason: format!("instruction list leaves {depth} values, not 1"),
            });
        }
        Ok(Program { code })
    }

    /// The instructions.
    pub fn code(&self) -> &[Op] {
        &self.code
    }

    /// The largest state index read plus one (0 if none).
    pub fn states_used(&self) -> usize {
        self.code
            .iter()
            .filter_map(|op| match op {
                Op::State(i) => Some(i + 1),
                _ => None,
            })
            .max()
            .unwrap_or(0)
    }

    /// The largest input index read plus one (0 if none).
    pub fn inputs_used(&self) -> usize {
        self.code
            .iter()
            .filter_map(|op| match op {
                Op::Input(i) => Some(i + 1),
                _ => None,
            })
            .max()
            .unwrap_or(0)
    }

    /// Evaluates the expression at time `t`, states `x` and inputs `u`.
    /// Does not allocate.
    ///
    /// # Panics
    /// If `x` or `u` is shorter than the program reads ([`Program::states_used`],
    /// [`Program::inputs_used`]): the models that own programs check this
    /// when they are built.
    pub fn eval(&self, t: f64, x: &[f64], u: &[f64]) -> f64 {
        let mut stack = [0.0f64; MAX_STACK];
        // `Program::new` proved every pop finds a value, depth <= MAX_STACK
        // and one value at the end, so `sp` stays in 1..=MAX_STACK below.
        let mut sp = 0usize;
        for op in &self.code {
            match *op {
                Op::Const(c) => {
                    stack[sp] = c;
                    sp += 1;
                }
                Op::State(i) => {
                    stack[sp] = x[i];
                    sp += 1;
                }
                Op::Input(i) => {
                    stack[sp] = u[i];
                    sp += 1;
                }
                Op::Time => {
                    stack[sp] = t;
                    sp += 1;
                }
                Op::Neg => stack[sp - 1] = -stack[sp - 1],
                Op::Call1(f) => {
                    let a = stack[sp - 1];
                    stack[sp - 1] = match f {
                        Func1::Exp => a.exp(),
                        Func1::Log => a.ln(),
                        Func1::Sin => a.sin(),
                        Func1::Cos => a.cos(),
                        Func1::Tan => a.tan(),
                        Func1::Sqrt => a.sqrt(),
                        Func1::Abs => a.abs(),
                        Func1::Tanh => a.tanh(),
                    };
                }
                binary => {
                    sp -= 1;
                    let (a, b) = (stack[sp - 1], stack[sp]);
                    stack[sp - 1] = match binary {
                        Op::Add => a + b,
                        Op::Sub => a - b,
                        Op::Mul => a * b,
                        Op::Div => a / b,
                        Op::Pow | Op::Call2(Func2::Pow) => a.powf(b),
                        Op::Call2(Func2::Min) => a.min(b),
                        Op::Call2(Func2::Max) => a.max(b),
                        // The arms above cover every binary instruction.
                        _ => f64::NAN,
                    };
                }
            }
        }
        stack[0]
    }
}

/// Parses and compiles `text` with the names of `symbols`.
///
/// # Errors
/// [`ExprError`] with the column of a syntax error, an unknown name or
/// function, a wrong number of arguments, or a too long/deep expression.
pub fn compile(text: &str, symbols: &dyn Symbols) -> Result<Program, ExprError> {
    let code = parse(text, symbols)?;
    Program::new(code)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(name: &str) -> Option<Symbol> {
        match name {
            "x" => Some(Symbol::State(0)),
            "y" => Some(Symbol::State(1)),
            "u" => Some(Symbol::Input(0)),
            "k" => Some(Symbol::Const(2.0)),
            _ => None,
        }
    }

    fn ev(s: &str, x: &[f64], u: &[f64]) -> f64 {
        compile(s, &names)
            .unwrap_or_else(|e| panic!("{s}: {e}"))
            .eval(0.5, x, u)
    }

    #[test]
    fn precedence_associativity_and_functions() {
        let x = [3.0, -2.0];
        let u = [0.25];
        // Values computed by hand from the usual rules.
        assert_eq!(ev("1 + 2 * 3", &x, &u), 7.0);
        assert_eq!(ev("(1 + 2) * 3", &x, &u), 9.0);
        assert_eq!(ev("2 ^ 3 ^ 2", &x, &u), 512.0);
        assert_eq!(ev("2 ** 3", &x, &u), 8.0);
        assert_eq!(ev("-x^2", &x, &u), -9.0);
        assert_eq!(ev("10 - 4 - 3", &x, &u), 3.0);
        assert_eq!(ev("8 / 4 / 2", &x, &u), 1.0);
        assert_eq!(ev("k*x + y", &x, &u), 4.0);
        assert_eq!(ev("--x", &x, &u), 3.0);
        assert_eq!(ev("+x", &x, &u), 3.0);
        assert_eq!(ev("t", &x, &u), 0.5);
        assert_eq!(ev("2*pi", &x, &u), std::f64::consts::TAU);
        assert_eq!(ev("1.5e1 + .5", &x, &u), 15.5);
        assert_eq!(ev("min(x, y) + max(x, y)", &x, &u), 1.0);
        assert_eq!(ev("pow(u, 0.5)", &x, &u), 0.5);
        assert_eq!(ev("abs(y)", &x, &u), 2.0);
        assert_eq!(ev("sqrt(x*x + y*y*4)", &x, &u), 5.0);
        let v = ev(
            "exp(u) + log(x) + sin(y) + cos(y) + tan(u) + tanh(y)",
            &x,
            &u,
        );
        let r = 0.25f64.exp()
            + 3f64.ln()
            + (-2f64).sin()
            + (-2f64).cos()
            + 0.25f64.tan()
            + (-2f64).tanh();
        assert_eq!(v, r);
    }

    #[test]
    fn errors_name_the_column() {
        let e = |s: &str| compile(s, &names).unwrap_err();
        let err = e("x + zz * 2");
        assert_eq!(err.column, 5);
        assert!(err.reason.contains("unknown name `zz`"), "{err}");
        let err = e("sinh(x)");
        assert_eq!(err.column, 1);
        assert!(err.reason.contains("unknown function `sinh`"), "{err}");
        assert_eq!(e("x + * 2").column, 5);
        assert_eq!(e("(x + 2").column, 7);
        assert_eq!(e("x 2").column, 3);
        assert_eq!(e("x $ 2").column, 3);
        assert_eq!(e("").column, 1);
        let err = e("pow(x)");
        assert!(err.reason.contains("2 arguments"), "{err}");
        let err = e("exp(x, y)");
        assert!(err.reason.contains("1 argument"), "{err}");
        let err = e("1e999");
        assert!(err.reason.contains("finite"), "{err}");
        let deep = format!("{}x{}", "(".repeat(300), ")".repeat(300));
        assert!(compile(&deep, &names).is_err());
        let wide = format!("{}1", "1+(".repeat(70)) + &")".repeat(70);
        assert!(e(&wide).reason.contains("nested"));
        assert!(e(&"x+".repeat(MAX_LEN)).reason.contains("longer"));
    }
}
