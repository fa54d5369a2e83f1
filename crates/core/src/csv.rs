//! The CSV dialect of flowtwin's input files (`frames.csv`, speed logs, calibration points):
//! comma-separated fields, each optionally quoted as RFC 4180 has it (`"a, b"`, `"say ""hi"""`),
//! surrounding white space trimmed, and a UTF-8 byte-order mark at the start of the file ignored
//! (spreadsheet programs write one).

/// The text without a leading UTF-8 byte-order mark.
pub fn strip_bom(text: &str) -> &str {
    text.strip_prefix('\u{feff}').unwrap_or(text)
}

/// The fields of one line, unquoted and trimmed. An unclosed quote runs to the end of the line.
pub fn fields(line: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut field = String::new();
    let mut chars = line.chars().peekable();
    let mut quoted = false;
    // Whether the current field was quoted: its white space inside the quotes is kept.
    let mut was_quoted = false;
    while let Some(c) = chars.next() {
        match (c, quoted) {
            ('"', true) if chars.peek() == Some(&'"') => {
                field.push('"');
                chars.next();
            }
            ('"', true) => quoted = false,
            ('"', false) if field.trim().is_empty() => {
                field.clear();
                quoted = true;
                was_quoted = true;
            }
            (',', false) => {
                out.push(finish(&mut field, was_quoted));
                was_quoted = false;
            }
            (c, _) => field.push(c),
        }
    }
    out.push(finish(&mut field, was_quoted));
    out
}

fn finish(field: &mut String, quoted: bool) -> String {
    let f = std::mem::take(field);
    if quoted {
        // Only what follows the closing quote is trimmed.
        f.trim_end().to_owned()
    } else {
        f.trim().to_owned()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quoted_and_plain_fields() {
        assert_eq!(fields("a.png, 0.5 ,1"), ["a.png", "0.5", "1"]);
        assert_eq!(
            fields(r#""frame, one.png",0,"1.2""#),
            ["frame, one.png", "0", "1.2"]
        );
        assert_eq!(fields(r#""say ""hi""",x"#), [r#"say "hi""#, "x"]);
        assert_eq!(fields(""), [""]);
        assert_eq!(fields("a,,b"), ["a", "", "b"]);
        assert_eq!(strip_bom("\u{feff}file,t"), "file,t");
        assert_eq!(strip_bom("file,t"), "file,t");
    }
}
