//! The CSV files of flowtwin (docs/formats.md), read and written in one dialect through the `csv`
//! crate: comma-separated, fields quoted as RFC 4180 has it (`"a, b"`, `"say ""hi"""`), surrounding
//! white space trimmed, a UTF-8 byte-order mark at the start ignored (spreadsheet programs write one),
//! blank lines skipped, columns beyond those a row names ignored.
//!
//! A file's rows are a serde type that names its columns ([`Row`]). [`Table`] finds them in the
//! header and checks every cell before serde sees it (present; a finite number where the column holds
//! one), so that a reader can drop a bad row with a warning naming its line and column instead of
//! refusing the whole file.

use std::fmt;
use std::marker::PhantomData;

use serde::de::DeserializeOwned;

/// What a column holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Cell {
    /// Any text that is not empty.
    Text,
    /// A finite number (`f64`'s syntax).
    Number,
}

/// A column of a row type: its header name and what it holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Column {
    pub name: &'static str,
    pub cell: Cell,
}

impl Column {
    pub const fn text(name: &'static str) -> Column {
        Column {
            name,
            cell: Cell::Text,
        }
    }

    pub const fn number(name: &'static str) -> Column {
        Column {
            name,
            cell: Cell::Number,
        }
    }
}

/// A row of a CSV file: a serde type whose fields are the columns it names.
pub trait Row: DeserializeOwned {
    /// The columns, in the order a file without a header has them.
    const COLUMNS: &'static [Column];
}

/// How a file's header is found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Header {
    /// The first row names the columns, in any order, spelt exactly.
    Required,
    /// A first row with a cell that is not a number names the columns (in any letter case); without
    /// one the file's first columns are the row's, in [`Row::COLUMNS`] order.
    Optional,
}

/// What a file's format adds to the shared dialect.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rules {
    pub header: Header,
    /// Whether a line starting with `#` is a comment.
    pub comments: bool,
}

/// Why a file has no rows to read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum TableError {
    #[error("empty file, expected the header {expected}")]
    Empty { expected: String },
    #[error("header must name the columns {expected}, found `{found}`")]
    Columns {
        /// The header's 1-based line.
        line: u64,
        expected: String,
        found: String,
    },
}

/// The rows of a CSV text, each with its 1-based line: the row, or why that line is not one.
pub struct Table<'a, R> {
    records: csv::StringRecordsIntoIter<&'a [u8]>,
    text: &'a [u8],
    comments: bool,
    /// A byte offset of the text already counted, and its 1-based line.
    counted: (usize, u64),
    /// Where each of the row's columns is in a record.
    at: Vec<usize>,
    /// The row's column names, the header serde reads the checked cells by.
    names: csv::StringRecord,
    /// The first record, when it turned out to be data (no optional header).
    pending: Option<csv::StringRecord>,
    row: PhantomData<R>,
}

impl<'a, R: Row> Table<'a, R> {
    /// Reads the header (see [`Rules`]); the rows follow as the table is iterated.
    pub fn new(text: &'a str, rules: Rules) -> Result<Self, TableError> {
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
        let mut records = csv::ReaderBuilder::new()
            .has_headers(false)
            .flexible(true)
            .trim(csv::Trim::All)
            // Lines end at `\n` only, as a text editor numbers them; the `\r` of a `\r\n` end is
            // trimmed with the white space.
            .terminator(csv::Terminator::Any(b'\n'))
            .comment(rules.comments.then_some(b'#'))
            .from_reader(text.as_bytes())
            .into_records();
        let expected = || {
            let names: Vec<&str> = R::COLUMNS.iter().map(|c| c.name).collect();
            names.join(",")
        };
        let first = records
            .by_ref()
            .filter_map(Result::ok)
            .find(|r| !skipped(r, rules.comments));
        let mut table = Table {
            records,
            text: text.as_bytes(),
            comments: rules.comments,
            counted: (0, 1),
            at: (0..R::COLUMNS.len()).collect(),
            names: R::COLUMNS.iter().map(|c| c.name).collect(),
            pending: None,
            row: PhantomData,
        };
        let Some(first) = first else {
            return match rules.header {
                Header::Required => Err(TableError::Empty {
                    expected: expected(),
                }),
                Header::Optional => Ok(table),
            };
        };
        let any_case = match rules.header {
            Header::Required => false,
            Header::Optional if first.iter().all(|f| f.parse::<f64>().is_ok()) => {
                table.pending = Some(first);
                return Ok(table);
            }
            Header::Optional => true,
        };
        let find = |name: &str| {
            first.iter().position(|f| match any_case {
                true => f.eq_ignore_ascii_case(name),
                false => f == name,
            })
        };
        match R::COLUMNS.iter().map(|c| find(c.name)).collect() {
            Some(at) => table.at = at,
            None => {
                return Err(TableError::Columns {
                    line: table.line_of(first.position()),
                    expected: expected(),
                    found: first.iter().collect::<Vec<_>>().join(","),
                });
            }
        }
        Ok(table)
    }

    /// The 1-based line of the record at `position`. The csv crate's record position is where the
    /// previous record ended, before the blank and comment lines it skipped, so lines are counted
    /// here from there on.
    fn line_of(&mut self, position: Option<&csv::Position>) -> u64 {
        let text = self.text;
        let (done, mut line) = self.counted;
        let mut start = position
            .map_or(done, |p| p.byte() as usize)
            .clamp(done, text.len());
        loop {
            match text.get(start) {
                Some(b'\n' | b'\r') => start += 1,
                Some(b'#') if self.comments => {
                    start += memchr_newline(&text[start..]).map_or(text.len() - start, |i| i + 1)
                }
                _ => break,
            }
        }
        line += text[done..start].iter().filter(|&&b| b == b'\n').count() as u64;
        self.counted = (start, line);
        line
    }

    /// The row of a record, or why it is not one (names the column).
    fn row(&self, record: &csv::StringRecord) -> Result<R, String> {
        let mut cells = csv::StringRecord::with_capacity(64, R::COLUMNS.len());
        for (column, &i) in R::COLUMNS.iter().zip(&self.at) {
            let cell = record.get(i).unwrap_or_default();
            if cell.is_empty() {
                return Err(format!("missing field `{}`", column.name));
            }
            if column.cell == Cell::Number && !cell.parse::<f64>().is_ok_and(f64::is_finite) {
                return Err(format!(
                    "`{}` = `{cell}` is not a finite number",
                    column.name
                ));
            }
            cells.push_field(cell);
        }
        cells
            .deserialize(Some(&self.names))
            .map_err(|e| e.to_string())
    }
}

impl<R: Row> Iterator for Table<'_, R> {
    type Item = (u64, Result<R, String>);

    fn next(&mut self) -> Option<Self::Item> {
        let record = match self.pending.take() {
            Some(r) => r,
            None => loop {
                match self.records.next()? {
                    Ok(r) if skipped(&r, self.comments) => continue,
                    Ok(r) => break r,
                    Err(e) => return Some((self.line_of(e.position()), Err(e.to_string()))),
                }
            },
        };
        Some((self.line_of(record.position()), self.row(&record)))
    }
}

/// A blank line (white space only) or, where the format has them, a comment indented by white space.
fn skipped(record: &csv::StringRecord, comments: bool) -> bool {
    (record.len() == 1 && record[0].is_empty())
        || (comments && record.get(0).is_some_and(|f| f.starts_with('#')))
}

fn memchr_newline(bytes: &[u8]) -> Option<usize> {
    bytes.iter().position(|&b| b == b'\n')
}

/// A CSV writer in the dialect: `\n` line ends, a field quoted only where it has to be. With
/// `header`, the first row serialized writes the row type's field names before it.
pub fn writer<W: std::io::Write>(w: W, header: bool) -> csv::Writer<W> {
    csv::WriterBuilder::new().has_headers(header).from_writer(w)
}

/// A writer's error as the I/O error it is (a full disk stays `StorageFull`), or as an I/O error
/// carrying it (a row serde could not write).
pub fn into_io(e: csv::Error) -> std::io::Error {
    if !e.is_io_error() {
        return std::io::Error::other(e);
    }
    match e.into_kind() {
        csv::ErrorKind::Io(e) => e,
        other => std::io::Error::other(format!("{other:?}")),
    }
}

/// A number written with `N` decimals (`{:.N}`), as a serde field: `#[serde(serialize_with =
/// "decimals::<N, _>")]`.
pub fn decimals<const N: usize, S: serde::Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
    s.collect_str(&format_args!("{v:.N$}"))
}

/// A number with `.1` decimals, in exponent notation from 1e12 on: a timestamp of 1e300 s from a
/// broken clock is `1e300` in a file, not 301 digits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fixed(pub f64, pub usize);

impl fmt::Display for Fixed {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.0.abs() < 1e12 || !self.0.is_finite() {
            write!(f, "{:.*}", self.1, self.0)
        } else {
            write!(f, "{:e}", self.0)
        }
    }
}

impl serde::Serialize for Fixed {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, PartialEq, serde::Deserialize)]
    struct Sample {
        name: String,
        t: f64,
    }

    impl Row for Sample {
        const COLUMNS: &'static [Column] = &[Column::text("name"), Column::number("t")];
    }

    const REQUIRED: Rules = Rules {
        header: Header::Required,
        comments: false,
    };

    fn rows(text: &str, rules: Rules) -> Vec<(u64, Result<Sample, String>)> {
        Table::<Sample>::new(text, rules)
            .expect("a header")
            .collect()
    }

    fn sample(name: &str, t: f64) -> Result<Sample, String> {
        Ok(Sample {
            name: name.into(),
            t,
        })
    }

    #[test]
    fn quoted_trimmed_and_reordered_cells_after_a_bom() {
        let text =
            "\u{feff}\"t\", name ,extra\n 0.5 ,\"a, b.png\",x\n\n  \n\"1e3\",\"say \"\"hi\"\"\"\n";
        assert_eq!(
            rows(text, REQUIRED),
            [
                (2, sample("a, b.png", 0.5)),
                (5, sample("say \"hi\"", 1000.0))
            ]
        );
    }

    #[test]
    fn a_bad_cell_names_its_column_and_the_row_only_is_lost() {
        let got = rows("name,t\na,\n,1\nb,inf\nc,x\nd,2\ne\n", REQUIRED);
        let reasons: Vec<(u64, String)> = got
            .iter()
            .filter_map(|(line, r)| r.as_ref().err().map(|e| (*line, e.clone())))
            .collect();
        assert_eq!(
            reasons,
            [
                (2, "missing field `t`".to_owned()),
                (3, "missing field `name`".to_owned()),
                (4, "`t` = `inf` is not a finite number".to_owned()),
                (5, "`t` = `x` is not a finite number".to_owned()),
                (7, "missing field `t`".to_owned()),
            ]
        );
        assert_eq!(got[4], (6, sample("d", 2.0)));
        // Lines as an editor numbers them, across CRLF line ends, blank lines and a quoted line end;
        // a lone `\r` ends no line.
        let text = "\r\nname,t\r\n\r\n\"a\r\nb\",1\r\nc,x\r\nd,1\re,2\n";
        let got = rows(text, REQUIRED);
        let lines: Vec<u64> = got.iter().map(|(line, _)| *line).collect();
        assert_eq!(lines, [4, 6, 7]);
        assert_eq!(got[0].1, sample("a\r\nb", 1.0));
        assert_eq!(
            got[2].1,
            Err("`t` = `1\re` is not a finite number".to_owned())
        );
    }

    #[test]
    fn a_required_header_must_be_there_with_every_column() {
        let err = |text| Table::<Sample>::new(text, REQUIRED).err();
        assert_eq!(
            err(" \n"),
            Some(TableError::Empty {
                expected: "name,t".into()
            })
        );
        assert_eq!(
            err("\nname,T\na,1\n"),
            Some(TableError::Columns {
                line: 2,
                expected: "name,t".into(),
                found: "name,T".into()
            })
        );
        // The first of two columns of one name is read.
        assert_eq!(rows("t,name,t\n1,a,2\n", REQUIRED), [(2, sample("a", 1.0))]);
    }

    #[test]
    fn an_optional_header_in_any_case_or_none_and_comments() {
        let optional = Rules {
            header: Header::Optional,
            comments: true,
        };
        let text = "# points\nT,Name\n  # indented\n1,a\n";
        assert_eq!(rows(text, optional), [(4, sample("a", 1.0))]);
        let other_header = Table::<Sample>::new("1,x\n", optional).err();
        assert!(matches!(
            other_header,
            Some(TableError::Columns { line: 1, .. })
        ));
        // Numbers only: the first row is data, the columns in the row's order.
        #[derive(Debug, PartialEq, serde::Deserialize)]
        struct Pair {
            a: f64,
            b: f64,
        }
        impl Row for Pair {
            const COLUMNS: &'static [Column] = &[Column::number("a"), Column::number("b")];
        }
        let pairs: Vec<_> = Table::<Pair>::new("1,2,9\n3,4\n", optional)
            .expect("no header")
            .collect();
        assert_eq!(
            pairs,
            [
                (1, Ok(Pair { a: 1.0, b: 2.0 })),
                (2, Ok(Pair { a: 3.0, b: 4.0 }))
            ]
        );
        assert_eq!(Table::<Pair>::new("", optional).map(Iterator::count), Ok(0));
    }

    #[test]
    fn rows_are_written_with_their_decimals_and_quoted_only_where_needed() {
        #[derive(serde::Serialize)]
        struct Out<'a> {
            file: &'a str,
            #[serde(serialize_with = "decimals::<3, _>")]
            x: f64,
            t: Fixed,
            empty: Option<u32>,
        }
        let mut w = writer(Vec::new(), true);
        for (file, x, t) in [("a.png", 1.0, 0.5), ("b, c.png", f64::NAN, 2e300)] {
            w.serialize(Out {
                file,
                x,
                t: Fixed(t, 6),
                empty: None,
            })
            .expect("writes");
        }
        let text = String::from_utf8(w.into_inner().expect("flushed")).expect("UTF-8");
        assert_eq!(
            text,
            "file,x,t,empty\na.png,1.000,0.500000,\n\"b, c.png\",NaN,2e300,\n"
        );
    }
}
