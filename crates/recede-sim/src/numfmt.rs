//! Compact number formatting shared by the plot ticks and the report.

/// Formats `x` with at most `digits` significant digits, trailing zeros
/// trimmed; scientific notation outside `[1e-4, 1e6)`.
pub fn sig(x: f64, digits: usize) -> String {
    let digits = digits.max(1);
    if x.is_nan() {
        return "NaN".into();
    }
    if x.is_infinite() {
        return if x > 0.0 { "inf".into() } else { "-inf".into() };
    }
    if x == 0.0 {
        return "0".into();
    }
    let e = x.abs().log10().floor() as i32;
    if (-4..6).contains(&e) {
        let decimals = (digits as i32 - 1 - e).max(0) as usize;
        let s = format!("{x:.decimals$}");
        let s = trim_zeros(&s);
        if s == "-0" {
            "0".into()
        } else {
            s
        }
    } else {
        let s = format!("{:.*e}", digits - 1, x);
        match s.split_once('e') {
            Some((mantissa, exp)) => format!("{}e{}", trim_zeros(mantissa), exp),
            None => s,
        }
    }
}

fn trim_zeros(s: &str) -> String {
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s.to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::sig;

    #[test]
    fn four_significant_digits() {
        assert_eq!(sig(0.0, 4), "0");
        assert_eq!(sig(1.0, 4), "1");
        assert_eq!(sig(1.23456789, 4), "1.235");
        assert_eq!(sig(-123.456, 4), "-123.5");
        assert_eq!(sig(99999.0, 4), "99999");
        assert_eq!(sig(0.000123456, 4), "0.0001235");
        assert_eq!(sig(1.5e-7, 4), "1.5e-7");
        assert_eq!(sig(2.0e9, 4), "2e9");
        assert_eq!(sig(-0.00001, 4), "-1e-5");
        assert_eq!(sig(9.99996, 4), "10");
        assert_eq!(sig(f64::NAN, 4), "NaN");
        assert_eq!(sig(f64::NEG_INFINITY, 4), "-inf");
    }
}
