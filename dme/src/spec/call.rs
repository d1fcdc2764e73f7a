//! The one parser of the `name` / `name(arg, ...)` strings that specs use for activations,
//! initialisers and softmax temperatures: `"relu"`, `"leaky_relu(0.2)"`, `"uniform(0, 10)"`.

use crate::error::{Error, Result};

/// A parsed `name(args)`: the name in lower case and its numeric arguments (none without
/// parentheses).
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Call {
    pub name: String,
    pub args: Vec<f64>,
}

/// Parses `text` as `name` or `name(a, b, ...)`; `what` names the kind of value in errors.
pub(crate) fn parse_call(what: &'static str, text: &str) -> Result<Call> {
    let err = |reason: String| Error::Parse { what, text: text.to_string(), reason };
    let t = text.trim();
    let Some(open) = t.find('(') else {
        return Ok(Call { name: t.to_ascii_lowercase(), args: Vec::new() });
    };
    let inner = t[open + 1..].strip_suffix(')').ok_or_else(|| err("missing ')'".into()))?;
    let args = inner
        .split(',')
        .map(|a| {
            a.trim().parse::<f64>().map_err(|_| err(format!("{:?} is not a number", a.trim())))
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(Call { name: t[..open].trim().to_ascii_lowercase(), args })
}

/// A number as specs write it: the shorter of its plain and exponent forms (`0.2`, `10`,
/// `1e39` rather than forty digits), both of which read back to the same f64.
pub(crate) fn shortest(v: f64) -> String {
    let (plain, exp) = (format!("{v}"), format!("{v:e}"));
    if exp.len() < plain.len() {
        exp
    } else {
        plain
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_are_written_shortest() {
        assert_eq!(shortest(0.2), "0.2");
        assert_eq!(shortest(1e39), "1e39");
        assert_eq!(shortest(-1e-5), "-1e-5");
    }

    #[test]
    fn names_and_arguments() {
        assert_eq!(parse_call("x", " ReLU ").unwrap(), Call { name: "relu".into(), args: vec![] });
        assert_eq!(
            parse_call("x", "uniform(0, 10)").unwrap(),
            Call { name: "uniform".into(), args: vec![0.0, 10.0] }
        );
        assert_eq!(parse_call("x", "elu( 0.5 )").unwrap().args, vec![0.5]);
    }

    #[test]
    fn malformed_calls_are_named() {
        let e = parse_call("activation", "elu(0.5").unwrap_err().to_string();
        assert!(e.contains("activation") && e.contains("missing ')'"), "{e}");
        let e = parse_call("beta_init", "uniform(a, 1)").unwrap_err().to_string();
        assert!(e.contains("\"a\" is not a number"), "{e}");
        assert!(parse_call("x", "elu()").is_err());
    }
}
