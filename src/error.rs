//! Shared error vocabulary for parameter validation.

use thiserror::Error;

/// A parameter value that cannot be used, with its name and what was expected.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("parameter `{name}` = {value} is invalid: expected {expected}")]
pub struct ParamError {
    /// Name of the parameter as it appears in configs (`k`, `tau`, `glass_radius_m`, …).
    pub name: &'static str,
    /// The value that failed the check, as given (possibly NaN or infinite).
    pub value: f64,
    /// What a valid value looks like (`"finite and > 0"`).
    pub expected: &'static str,
}

/// Checks that `value` is finite and strictly positive.
pub fn positive(name: &'static str, value: f64) -> Result<f64, ParamError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(ParamError { name, value, expected: "finite and > 0" })
    }
}

/// Checks that `value` is finite and not negative.
pub fn non_negative(name: &'static str, value: f64) -> Result<f64, ParamError> {
    if value.is_finite() && value >= 0.0 {
        Ok(value)
    } else {
        Err(ParamError { name, value, expected: "finite and >= 0" })
    }
}

/// Checks that `value` lies in `[min, max]` (`expected` says so in words, e.g.
/// `"in [0.1, 600] s"`). The upper bounds of durations keep every conversion to a
/// `Duration` or an `Instant` exact, and a deadline a deadline.
pub fn in_range(name: &'static str, value: f64, min: f64, max: f64, expected: &'static str) -> Result<f64, ParamError> {
    if value.is_finite() && value >= min && value <= max {
        Ok(value)
    } else {
        Err(ParamError { name, value, expected })
    }
}

/// Checks that `value` is finite.
pub fn finite(name: &'static str, value: f64) -> Result<f64, ParamError> {
    if value.is_finite() { Ok(value) } else { Err(ParamError { name, value, expected: "a finite number" }) }
}

/// Checks that a count is at least `min`.
pub fn count_at_least(name: &'static str, value: usize, min: usize) -> Result<usize, ParamError> {
    if value >= min {
        Ok(value)
    } else {
        Err(ParamError { name, value: value as f64, expected: if min <= 1 { "at least 1" } else { "at least 2" } })
    }
}

/// A RON parse error in words, with its 1-based line and column. An unknown field names the
/// fields that are allowed there and the closest one ("unknown field `sede` — did you mean
/// `seed`?"): a misspelt setting is an error, never silently a default. `text` is what was
/// parsed: a fraction where a whole number belongs (`kernels: 15.5`) is named as such,
/// not as the parser's "expected comma".
pub fn ron_error(e: &ron::error::SpannedError, text: &str) -> (usize, usize, String) {
    let (line, col) = (e.span.start.line, e.span.start.col);
    if let Some(number) = fraction_at(text, line, col) {
        return (
            line,
            col,
            format!(
                "`{number}` is not a whole number: this field counts (use e.g. `{}`)",
                number.split('.').next().unwrap_or("1")
            ),
        );
    }
    let message = match &e.code {
        ron::Error::NoSuchStructField { expected, found, outer } => {
            let place = outer.as_ref().map(|o| format!(" in `{o}`")).unwrap_or_default();
            match closest(found, expected) {
                Some(c) => format!("unknown field `{found}`{place} — did you mean `{c}`?"),
                None => format!("unknown field `{found}`{place}; known fields: {}", expected.join(", ")),
            }
        }
        other => other.to_string(),
    };
    (e.span.start.line, e.span.start.col, message)
}

/// The number written at 1-based `line`/`col` of `text` when the parser stopped at its
/// decimal point (it read the integer part as a whole number and then met `.`).
fn fraction_at(text: &str, line: usize, col: usize) -> Option<String> {
    let row: Vec<char> = text.lines().nth(line.checked_sub(1)?)?.chars().collect();
    let at = col.checked_sub(1)?;
    if row.get(at) != Some(&'.') || !row.get(at + 1).is_some_and(char::is_ascii_digit) {
        return None;
    }
    let start = (0..at).rev().take_while(|&i| row[i].is_ascii_digit() || row[i] == '-').last()?;
    let end = (at + 1..row.len()).take_while(|&i| row[i].is_ascii_digit()).last()?;
    Some(row[start..=end].iter().collect())
}

/// The candidate closest to `word` by edit distance, if it is close enough to be a typo.
pub fn closest<'a>(word: &str, candidates: &[&'a str]) -> Option<&'a str> {
    let best = candidates.iter().map(|c| (levenshtein(word, c), *c)).min_by_key(|(d, _)| *d)?;
    (best.0 <= (word.chars().count() / 3).max(2)).then_some(best.1)
}

fn levenshtein(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut prev = row[0];
        row[0] = i + 1;
        for (j, cb) in b.iter().enumerate() {
            let cur = row[j + 1];
            row[j + 1] = if ca == *cb { prev } else { 1 + prev.min(row[j]).min(row[j + 1]) };
            prev = cur;
        }
    }
    row[b.len()]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn closest_field_is_suggested_only_when_it_looks_like_a_typo() {
        assert_eq!(levenshtein("sede", "seed"), 2);
        assert_eq!(closest("sede", &["name", "seed", "fill_g"]), Some("seed"));
        assert_eq!(closest("neck_radus_m", &["neck_radius_m", "bottle_radius_m"]), Some("neck_radius_m"));
        assert_eq!(closest("gremlins", &["seed", "name"]), None);
    }
}
