//! A TOML error in one line, `line L, column C: message` (docs/spec.md §10: every file error
//! names its line and column): the `toml` crate's own Display draws the source line with a
//! caret over several lines, which a one-line `navcal: error:` report and a log cannot hold.

/// The position, the line's text (the key is often only there: "invalid value: integer
/// `-1`, expected u64" does not name `seed`) and the message of `e`, a parse or
/// deserialisation error of `text`.
pub fn one_line(e: &toml::de::Error, text: &str) -> String {
    let message = e.message().trim().replace('\n', " ");
    match e.span() {
        Some(span) => {
            let (line, col) = crate::camera_file::line_col(text, span.start);
            let source = text
                .lines()
                .nth(line.saturating_sub(1) as usize)
                .unwrap_or("")
                .trim();
            let shown: String = source.chars().take(60).collect();
            let more = if shown.len() < source.len() {
                "…"
            } else {
                ""
            };
            format!("line {line}, column {col} (`{shown}{more}`): {message}")
        }
        None => message,
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_type_error_is_one_line_with_its_position() {
        let text = "seed = 11\nimages = \"x\"\n";
        #[derive(serde::Deserialize, Debug)]
        #[allow(dead_code)]
        struct S {
            seed: u64,
            images: usize,
        }
        let e = toml::from_str::<S>(text).unwrap_err();
        let m = super::one_line(&e, text);
        assert!(!m.contains('\n'), "{m}");
        assert!(
            m.starts_with("line 2, column 10 (`images = \"x\"`): invalid type"),
            "{m}"
        );
    }
}
