//! A nonlinear plant written as text: `xdot = f(t, x, u)` and optionally
//! `y = g(t, x, u)`, one expression per state (output), compiled once by
//! [`crate::expr`] and evaluated without allocation. It implements
//! [`recede::Dynamics`], so the simulator, the numerical linearisation of the
//! linear controller and nonlinear MPC all use the same model.

use crate::error::{PlantError, Result};
use crate::expr::{compile, Program, Symbol};
use recede::Dynamics;
use std::collections::BTreeMap;

/// Most states, inputs or parameters of a text model.
pub const MAX_NAMES: usize = 1000;

/// The text of an ODE model (plain data).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct OdeSpec {
    /// State names, in order.
    pub states: Vec<String>,
    /// Input names, in order.
    pub inputs: Vec<String>,
    /// Parameters: name and value (constants in the expressions).
    pub params: BTreeMap<String, f64>,
    /// One right-hand side per state.
    pub rhs: Vec<String>,
    /// Output expressions (`None`: the outputs are the states).
    pub outputs: Option<Vec<String>>,
}

/// A compiled ODE model.
#[derive(Debug, Clone, PartialEq)]
pub struct OdeModel {
    states: Vec<String>,
    inputs: Vec<String>,
    rhs: Vec<Program>,
    outputs: Option<Vec<Program>>,
}

fn is_identifier(s: &str) -> bool {
    let mut c = s.chars();
    c.next().is_some_and(|f| f.is_alphabetic() || f == '_')
        && c.all(|ch| ch.is_alphanumeric() || ch == '_')
}

const RESERVED: [&str; 14] = [
    "t", "pi", "exp", "log", "ln", "sin", "cos", "tan", "sqrt", "abs", "tanh", "pow", "min", "max",
];

impl OdeModel {
    /// Compiles the expressions of `spec`.
    ///
    /// # Errors
    /// [`PlantError::Setting`] for bad or repeated names, a non-finite
    /// parameter, or an expression count that differs from the states;
    /// [`PlantError::Expression`] (naming `rhs[i]` or `outputs[i]` and the
    /// column) for a syntax error or an unknown name.
    pub fn new(spec: &OdeSpec) -> Result<Self> {
        let setting = |name: &str, reason: String| PlantError::Setting {
            name: name.into(),
            reason,
        };
        if spec.states.is_empty() {
            return Err(setting("states", "need at least one state".into()));
        }
        for (what, n) in [
            ("states", spec.states.len()),
            ("inputs", spec.inputs.len()),
            ("params", spec.params.len()),
        ] {
            if n > MAX_NAMES {
                return Err(setting(what, format!("{n} names (at most {MAX_NAMES})")));
            }
        }
        let mut seen: BTreeMap<&str, &str> = BTreeMap::new();
        let all = spec
            .states
            .iter()
            .map(|s| ("states", s.as_str()))
            .chain(spec.inputs.iter().map(|s| ("inputs", s.as_str())))
            .chain(spec.params.keys().map(|s| ("params", s.as_str())));
        for (what, name) in all {
            if !is_identifier(name) {
                return Err(setting(
                    what,
                    format!(
                        "`{name}` is not a name (letters, digits, `_`; not starting with a digit)"
                    ),
                ));
            }
            if RESERVED.contains(&name) {
                return Err(setting(
                    what,
                    format!("`{name}` is reserved (time, pi or a function)"),
                ));
            }
            if let Some(prev) = seen.insert(name, what) {
                return Err(setting(
                    what,
                    format!("`{name}` is already one of the {prev}"),
                ));
            }
        }
        for (name, v) in &spec.params {
            if !v.is_finite() {
                return Err(PlantError::Parameter {
                    name: name.clone(),
                    value: *v,
                    reason: "must be finite".into(),
                });
            }
        }
        if spec.rhs.len() != spec.states.len() {
            return Err(setting(
                "rhs",
                format!(
                    "{} right-hand side(s) for {} state(s): give one expression per state",
                    spec.rhs.len(),
                    spec.states.len()
                ),
            ));
        }
        let lookup = |name: &str| -> Option<Symbol> {
            if let Some(i) = spec.states.iter().position(|s| s == name) {
                return Some(Symbol::State(i));
            }
            if let Some(i) = spec.inputs.iter().position(|s| s == name) {
                return Some(Symbol::Input(i));
            }
            spec.params.get(name).map(|&v| Symbol::Const(v))
        };
        let build = |what: &str, list: &[String]| -> Result<Vec<Program>> {
            list.iter()
                .enumerate()
                .map(|(i, text)| {
                    compile(text, &lookup).map_err(|e| PlantError::Expression {
                        item: format!("{what}[{i}]"),
                        column: e.column,
                        reason: e.reason,
                    })
                })
                .collect()
        };
        let rhs = build("rhs", &spec.rhs)?;
        let outputs = match &spec.outputs {
            None => None,
            Some(list) if list.is_empty() => {
                return Err(setting(
                    "outputs",
                    "an empty output list (omit it for y = x)".into(),
                ))
            }
            Some(list) if list.len() > MAX_NAMES => {
                return Err(setting(
                    "outputs",
                    format!("{} outputs (at most {MAX_NAMES})", list.len()),
                ))
            }
            Some(list) => Some(build("outputs", list)?),
        };
        Ok(OdeModel {
            states: spec.states.clone(),
            inputs: spec.inputs.clone(),
            rhs,
            outputs,
        })
    }

    /// The state names.
    pub fn state_names(&self) -> &[String] {
        &self.states
    }

    /// The input names.
    pub fn input_names(&self) -> &[String] {
        &self.inputs
    }

    /// The compiled right-hand sides.
    pub fn rhs_programs(&self) -> &[Program] {
        &self.rhs
    }
}

impl Dynamics for OdeModel {
    fn nx(&self) -> usize {
        self.states.len()
    }
    fn nu(&self) -> usize {
        self.inputs.len()
    }
    fn ny(&self) -> usize {
        self.outputs.as_ref().map_or(self.states.len(), Vec::len)
    }
    fn rhs(&self, t: f64, x: &[f64], u: &[f64], _v: &[f64], dx: &mut [f64]) {
        // Every program reads only indices below nx / nu (the names came from
        // the state and input lists), and callers pass nx states and nu inputs.
        for (d, p) in dx.iter_mut().zip(&self.rhs) {
            *d = p.eval(t, x, u);
        }
    }
    fn output(&self, t: f64, x: &[f64], u: &[f64], _v: &[f64], y: &mut [f64]) {
        match &self.outputs {
            None => y.copy_from_slice(&x[..y.len()]),
            Some(ps) => {
                for (yi, p) in y.iter_mut().zip(ps) {
                    *yi = p.eval(t, x, u);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec() -> OdeSpec {
        OdeSpec {
            states: vec!["x".into(), "v".into()],
            inputs: vec!["F".into()],
            params: [("m".to_string(), 2.0), ("k".to_string(), 8.0)].into(),
            rhs: vec!["v".into(), "(F - k*x)/m".into()],
            outputs: Some(vec!["x".into(), "0.5*m*v^2".into()]),
        }
    }

    #[test]
    fn a_spring_mass_model_evaluates_to_the_hand_computed_values() {
        let m = OdeModel::new(&spec()).unwrap();
        assert_eq!((m.nx(), m.nu(), m.ny()), (2, 1, 2));
        let mut dx = [0.0; 2];
        m.rhs(0.0, &[0.5, 3.0], &[1.0], &[], &mut dx);
        assert_eq!(dx, [3.0, (1.0 - 4.0) / 2.0]);
        let mut y = [0.0; 2];
        m.output(0.0, &[0.5, 3.0], &[1.0], &[], &mut y);
        assert_eq!(y, [0.5, 9.0]);
    }

    #[test]
    fn bad_models_say_what_and_where() {
        let mut s = spec();
        s.rhs[1] = "(F - kk*x)/m".into();
        let e = OdeModel::new(&s).unwrap_err().to_string();
        assert!(
            e.contains("rhs[1]") && e.contains("column 6") && e.contains("`kk`"),
            "{e}"
        );
        let mut s = spec();
        s.rhs.pop();
        let e = OdeModel::new(&s).unwrap_err().to_string();
        assert!(e.contains("1 right-hand side(s) for 2 state(s)"), "{e}");
        let mut s = spec();
        s.inputs = vec!["x".into()];
        assert!(OdeModel::new(&s)
            .unwrap_err()
            .to_string()
            .contains("already"));
        let mut s = spec();
        s.params.insert("exp".into(), 1.0);
        assert!(OdeModel::new(&s)
            .unwrap_err()
            .to_string()
            .contains("reserved"));
        let mut s = spec();
        s.params.insert("z".into(), f64::NAN);
        assert!(OdeModel::new(&s).is_err());
    }
}
