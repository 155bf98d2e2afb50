//! Pose estimates in the BOP results CSV format.
//!
//! Header `scene_id,im_id,obj_id,score,R,t,time`; `R` is nine space-separated
//! floats (row-major), `t` three floats in millimetres, `time` the seconds
//! spent on the image (the same for every row of an image, or -1).

use std::collections::HashMap;
use std::fs::File;
use std::hash::{Hash, Hasher};
use std::io::{BufReader, Read, Write};
use std::path::{Path, PathBuf};

use crate::dataset::ImageId;
use crate::error::{Error, Result};
use crate::math::Pose;

pub mod check;

/// The header of a BOP results file.
pub const HEADER: [&str; 7] = ["scene_id", "im_id", "obj_id", "score", "R", "t", "time"];

/// One pose estimate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Estimate {
    /// The image.
    pub image: ImageId,
    /// Object id.
    pub obj_id: u32,
    /// Confidence score (higher is better).
    pub score: f64,
    /// Estimated pose (model to camera).
    pub pose: Pose,
    /// Seconds per image, or -1.
    pub time: f64,
    /// Line of the file the estimate came from (1 is the header), 0 if none.
    pub line: u64,
}

/// Reads a BOP results CSV, checking every field.
pub fn read_bop_results(path: &Path) -> Result<Vec<Estimate>> {
    open_bop_results(path)?.collect()
}

/// Parses the bytes of a BOP results CSV (`path` names it in errors).
pub fn parse_bop_results(path: &Path, bytes: &[u8]) -> Result<Vec<Estimate>> {
    BopResults::new(path, bytes)?.collect()
}

/// Opens a BOP results CSV to read it one row at a time.
pub fn open_bop_results(path: &Path) -> Result<BopResults<BufReader<File>>> {
    let file = File::open(path).map_err(|e| Error::read(path, e))?;
    BopResults::new(path, BufReader::new(file))
}

/// The rows of a BOP results CSV as estimates, read one at a time: memory
/// does not grow with the rows but for 16 bytes each, the fingerprint that
/// finds a row repeating an earlier one. Each item is an estimate or the
/// error (file, line and fault) that ends the file.
pub struct BopResults<R: Read> {
    path: PathBuf,
    records: csv::StringRecordsIntoIter<R>,
    /// Where each row's fingerprint (a 128-bit hash of its scene, image,
    /// object, score, R and t) was first seen.
    first_seen: HashMap<u128, u64>,
    /// Whether a repeated row is read (and counted) rather than refused.
    keep_repeats: bool,
    /// Rows read that repeat an earlier one.
    repeated: usize,
    failed: bool,
}

impl<R: Read> BopResults<R> {
    /// Reads and checks the header of `source` (`path` names it in errors).
    pub fn new(path: &Path, source: R) -> Result<Self> {
        let mut reader = csv::ReaderBuilder::new()
            .has_headers(true)
            .trim(csv::Trim::All)
            .from_reader(source);
        let header = reader.headers().map_err(|e| {
            let fault = csv_error_kind(&e);
            Error::data(path, format!("line 1: malformed CSV header: {fault}"))
        })?;
        if header.iter().all(str::is_empty) {
            return Err(Error::data(
                path,
                "is empty (expected the header scene_id,im_id,obj_id,score,R,t,time)",
            ));
        }
        if header.iter().ne(HEADER.iter().copied()) {
            return Err(Error::data(
                path,
                format!(
                    "line 1: header is '{}', expected '{}'",
                    header.iter().collect::<Vec<_>>().join(","),
                    HEADER.join(",")
                ),
            ));
        }
        Ok(BopResults {
            path: path.to_path_buf(),
            records: reader.into_records(),
            first_seen: HashMap::new(),
            keep_repeats: false,
            repeated: 0,
            failed: false,
        })
    }

    /// Reads a row that repeats an earlier one as an estimate of its own,
    /// as the BOP toolkit does (detection scores every row: a repeated one
    /// is a false positive), counting them ([`BopResults::repeated`]).
    #[must_use]
    pub fn keep_repeats(mut self) -> Self {
        self.keep_repeats = true;
        self
    }

    /// Rows read so far that repeat an earlier one (always 0 unless
    /// [`BopResults::keep_repeats`], since otherwise the first ends the file).
    pub fn repeated(&self) -> usize {
        self.repeated
    }

    fn estimate(&mut self, record: &csv::StringRecord) -> Result<Estimate> {
        let line = record.position().map_or(0, |p| p.line());
        let fail = |msg: String| Error::data(&self.path, format!("line {line}: {msg}"));
        if let Some(first) = self.first_seen.insert(row_fingerprint(record), line) {
            if !self.keep_repeats {
                return Err(fail(format!(
                    "repeats line {first} (the same image, object and pose)"
                )));
            }
            self.repeated += 1;
        }
        parse_row(record, line).map_err(|fault| fail(fault.message))
    }
}

/// What is wrong with a row of a results file ([`parse_row`]).
pub(crate) struct RowFault {
    /// The pose (not a rotation, or not finite) rather than a field's text.
    pub pose: bool,
    /// What is wrong, without the line.
    pub message: String,
}

/// The estimate a row of seven fields gives (`line` is its line), every
/// field checked.
pub(crate) fn parse_row(
    record: &csv::StringRecord,
    line: u64,
) -> std::result::Result<Estimate, RowFault> {
    let fail = |message: String| RowFault {
        pose: false,
        message,
    };
    let int = |i: usize| {
        record[i].parse::<u32>().map_err(|_| {
            fail(format!(
                "{} '{}' is not a non-negative integer",
                HEADER[i], &record[i]
            ))
        })
    };
    let float = |i: usize| {
        let v = record[i]
            .parse::<f64>()
            .map_err(|_| fail(format!("{} '{}' is not a number", HEADER[i], &record[i])))?;
        if v.is_finite() {
            Ok(v)
        } else {
            Err(fail(format!("{} is {v}", HEADER[i])))
        }
    };
    let floats = |i: usize, n: usize| -> std::result::Result<Vec<f64>, RowFault> {
        let values = record[i]
            .split_ascii_whitespace()
            .map(|s| {
                s.parse::<f64>()
                    .map_err(|_| fail(format!("{} has '{s}', which is not a number", HEADER[i])))
            })
            .collect::<std::result::Result<Vec<_>, _>>()?;
        if values.len() != n {
            return Err(fail(format!(
                "{} has {} values, expected {n}",
                HEADER[i],
                values.len()
            )));
        }
        Ok(values)
    };
    let r: [f64; 9] = floats(4, 9)?.try_into().expect("length checked");
    let t: [f64; 3] = floats(5, 3)?.try_into().expect("length checked");
    let pose = Pose::from_row_major(&r, &t);
    if let Some(message) = pose.rotation_fault() {
        return Err(RowFault {
            pose: true,
            message,
        });
    }
    Ok(Estimate {
        image: ImageId {
            scene_id: int(0)?,
            im_id: int(1)?,
        },
        obj_id: int(2)?,
        score: float(3)?,
        pose,
        time: float(6)?,
        line,
    })
}

impl<R: Read> Iterator for BopResults<R> {
    type Item = Result<Estimate>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.failed {
            return None;
        }
        let item = match self.records.next()? {
            Ok(record) => self.estimate(&record),
            Err(e) => {
                let line = e.position().map_or(0, |p| p.line());
                Err(Error::data(
                    &self.path,
                    format!("line {line}: malformed CSV row: {}", csv_error_kind(&e)),
                ))
            }
        };
        self.failed = item.is_err();
        Some(item)
    }
}

/// A 128-bit hash of a row's first six fields (scene, image, object, score,
/// R and t), with runs of whitespace inside a field read as one space: two
/// rows that say the same thing have the same fingerprint, and two that do
/// not collide with a chance of about 2^-128 per pair.
pub(crate) fn row_fingerprint(record: &csv::StringRecord) -> u128 {
    let half = |salt: u8| {
        let mut hasher = std::hash::DefaultHasher::new();
        salt.hash(&mut hasher);
        for field in record.iter().take(6) {
            for token in field.split_ascii_whitespace() {
                token.hash(&mut hasher);
            }
            0xFFu8.hash(&mut hasher);
        }
        hasher.finish()
    };
    (u128::from(half(0)) << 64) | u128::from(half(1))
}

/// A one-line description of a CSV error without its position.
pub(crate) fn csv_error_kind(e: &csv::Error) -> String {
    match e.kind() {
        csv::ErrorKind::UnequalLengths {
            expected_len, len, ..
        } => {
            format!("{len} fields, expected {expected_len}")
        }
        csv::ErrorKind::Utf8 { .. } => "not UTF-8 text".to_string(),
        _ => e.to_string(),
    }
}

/// Writes estimates as a BOP results CSV (lossless float formatting).
pub fn write_bop_results(mut out: impl Write, estimates: &[Estimate]) -> std::io::Result<()> {
    writeln!(out, "{}", HEADER.join(","))?;
    for e in estimates {
        let r = e.pose.rotation_row_major().map(|v| v.to_string()).join(" ");
        let t = e
            .pose
            .translation
            .iter()
            .map(|v| v.to_string())
            .collect::<Vec<_>>()
            .join(" ");
        writeln!(
            out,
            "{},{},{},{},{r},{t},{}",
            e.image.scene_id, e.image.im_id, e.obj_id, e.score, e.time
        )?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = "scene_id,im_id,obj_id,score,R,t,time\n\
        2,3,1,0.5,1 0 0 0 1 0 0 0 1,10 20 30,0.25\n";

    #[test]
    fn a_written_file_reads_back_identically() {
        let estimates = parse_bop_results(Path::new("x.csv"), GOOD.as_bytes()).unwrap();
        assert_eq!(estimates.len(), 1);
        assert_eq!(estimates[0].line, 2);
        let mut bytes = Vec::new();
        write_bop_results(&mut bytes, &estimates).unwrap();
        let again = parse_bop_results(Path::new("x.csv"), &bytes).unwrap();
        assert_eq!(estimates, again);
    }

    fn error_of(text: &str) -> String {
        parse_bop_results(Path::new("est.csv"), text.as_bytes())
            .unwrap_err()
            .to_string()
    }

    #[test]
    fn malformed_rows_name_the_file_line_and_fault() {
        let head = "scene_id,im_id,obj_id,score,R,t,time\n";
        assert!(error_of("a,b\n").contains("line 1: header"));
        assert!(error_of("").contains("is empty"));
        let e = error_of(&format!("{head}2,3,1,0.5,1 0 0 0 1 0 0 0,10 20 30,1\n"));
        assert!(e.starts_with("est.csv: line 2: R has 8 values"), "{e}");
        let e = error_of(&format!("{head}2,3,1,0.5,2 0 0 0 2 0 0 0 2,10 20 30,1\n"));
        assert!(e.contains("line 2: rotation is not orthonormal"), "{e}");
        let e = error_of(&format!("{head}2,3,1,0.5,NaN 0 0 0 1 0 0 0 1,10 20 30,1\n"));
        assert!(e.contains("line 2: pose has a NaN"), "{e}");
        let e = error_of(&format!(
            "{head}2,3,1,0.5,1 0 0 0 1 0 0 0 1,10 20 30,1\n2,3,1\n"
        ));
        assert!(
            e.contains("line 3: malformed CSV row: 3 fields, expected 7"),
            "{e}"
        );
        let e = error_of(&format!("{head}2,x,1,0.5,1 0 0 0 1 0 0 0 1,10 20 30,1\n"));
        assert!(e.contains("line 2: im_id 'x'"), "{e}");
    }
}
