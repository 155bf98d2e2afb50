//! Pose estimates in the BOP results CSV format.
//!
//! Header `scene_id,im_id,obj_id,score,R,t,time`; `R` is nine space-separated
//! floats (row-major), `t` three floats in millimetres, `time` the seconds
//! spent on the image (the same for every row of an image, or -1).

use std::collections::HashMap;
use std::io::Write;
use std::path::Path;

use crate::dataset::ImageId;
use crate::error::{Error, Result, read_file};
use crate::math::Pose;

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
    let bytes = read_file(path)?;
    parse_bop_results(path, &bytes)
}

/// Parses the bytes of a BOP results CSV (`path` names it in errors).
pub fn parse_bop_results(path: &Path, bytes: &[u8]) -> Result<Vec<Estimate>> {
    if bytes.iter().all(u8::is_ascii_whitespace) {
        return Err(Error::data(
            path,
            "is empty (expected the header scene_id,im_id,obj_id,score,R,t,time)",
        ));
    }
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(true)
        .trim(csv::Trim::All)
        .from_reader(bytes);
    let header = reader
        .headers()
        .map_err(|e| Error::data(path, format!("line 1: malformed CSV header: {e}")))?;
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
    let mut estimates = Vec::new();
    // Where each (scene, image, object, R, t) was first seen: a row that
    // repeats one is an error (it would count one estimate twice).
    let mut first_seen: HashMap<Vec<String>, u64> = HashMap::new();
    for record in reader.records() {
        let record = record.map_err(|e| {
            let line = e.position().map_or(0, |p| p.line());
            Error::data(
                path,
                format!("line {line}: malformed CSV row: {}", csv_error_kind(&e)),
            )
        })?;
        let line = record.position().map_or(0, |p| p.line());
        let fail = |msg: String| Error::data(path, format!("line {line}: {msg}"));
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
        let floats = |i: usize, n: usize| -> Result<Vec<f64>> {
            let values = record[i]
                .split_ascii_whitespace()
                .map(|s| {
                    s.parse::<f64>().map_err(|_| {
                        fail(format!("{} has '{s}', which is not a number", HEADER[i]))
                    })
                })
                .collect::<Result<Vec<_>>>()?;
            if values.len() != n {
                return Err(fail(format!(
                    "{} has {} values, expected {n}",
                    HEADER[i],
                    values.len()
                )));
            }
            Ok(values)
        };
        let key: Vec<String> = (0..6)
            .map(|i| {
                record[i]
                    .split_ascii_whitespace()
                    .collect::<Vec<_>>()
                    .join(" ")
            })
            .collect();
        if let Some(first) = first_seen.insert(key, line) {
            return Err(fail(format!(
                "repeats line {first} (the same image, object and pose)"
            )));
        }
        let r: [f64; 9] = floats(4, 9)?.try_into().expect("length checked");
        let t: [f64; 3] = floats(5, 3)?.try_into().expect("length checked");
        let pose = Pose::from_row_major(&r, &t);
        if let Some(fault) = pose.rotation_fault() {
            return Err(fail(fault));
        }
        estimates.push(Estimate {
            image: ImageId {
                scene_id: int(0)?,
                im_id: int(1)?,
            },
            obj_id: int(2)?,
            score: float(3)?,
            pose,
            time: float(6)?,
            line,
        });
    }
    Ok(estimates)
}

/// A one-line description of a CSV error without its position.
fn csv_error_kind(e: &csv::Error) -> String {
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
