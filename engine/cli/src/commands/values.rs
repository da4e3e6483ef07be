//! Parsers for flag values that clap does not know.

/// A comma-separated list of finite numbers, e.g. `--theta 0.7,1.3` (a newtype, because clap
/// treats a bare `Vec` as a repeated flag).
#[derive(Clone, Debug, PartialEq)]
pub struct FloatList(pub Vec<f64>);

pub fn float_list(text: &str) -> Result<FloatList, String> {
    text.split(',')
        .enumerate()
        .map(|(i, cell)| {
            let cell = cell.trim();
            match cell.parse::<f64>() {
                Ok(v) if v.is_finite() => Ok(v),
                Ok(_) => Err(format!("value {} ('{cell}') is not finite", i + 1)),
                Err(_) => Err(format!(
                    "value {} ('{cell}') is not a number; expected numbers separated by commas",
                    i + 1
                )),
            }
        })
        .collect::<Result<Vec<f64>, String>>()
        .map(FloatList)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lists() {
        assert_eq!(float_list("0.7, 1.3").unwrap().0, vec![0.7, 1.3]);
        assert!(float_list("1,,2").unwrap_err().contains("value 2"));
        assert!(float_list("inf").is_err());
    }
}
