//! `.npy` arrays (float32 written; float32, float64 and integer types read).

use crate::core::error::{Error, Result};
use crate::core::tensor::Tensor;
use std::path::Path;

/// A tensor encoded as a version-1 `.npy` file (little-endian float32, C order).
pub fn npy_bytes(t: &Tensor) -> Vec<u8> {
    let shape = match t.shape() {
        [] => "()".to_string(),
        [d] => format!("({d},)"),
        s => format!("({})", s.iter().map(|d| d.to_string()).collect::<Vec<_>>().join(", ")),
    };
    let mut header = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': {shape}, }}");
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut out = Vec::with_capacity(10 + header.len() + t.len() * 4);
    out.extend_from_slice(b"\x93NUMPY\x01\x00");
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    out.extend_from_slice(bytemuck::cast_slice(t.data()));
    out
}

/// Writes `t` to `path` as `.npy`.
pub fn write_npy(path: &Path, t: &Tensor) -> Result<()> {
    super::files::write_atomic(path, &npy_bytes(t))
}

/// Reads a `.npy` file of float32/float64/(u)int8/16/32/64 in C order as f32.
pub fn read_npy(path: &Path) -> Result<Tensor> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    parse_npy(&bytes).map_err(|m| Error::Input(format!("{}: {m}", path.display())))
}

fn field<'a>(header: &'a str, key: &str) -> std::result::Result<&'a str, String> {
    let at = header.find(&format!("'{key}'")).ok_or(format!("npy header lacks {key}"))?;
    let rest = header[at + key.len() + 2..].trim_start().trim_start_matches(':').trim_start();
    let end = if rest.starts_with('(') { rest.find(')').map(|i| i + 1) } else { rest.find([',', '}']) };
    Ok(rest[..end.ok_or("malformed npy header")?].trim())
}

/// Parses `.npy` bytes (see [`read_npy`]).
pub fn parse_npy(bytes: &[u8]) -> std::result::Result<Tensor, String> {
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return Err("not a .npy file".into());
    }
    let (hlen, start) = match bytes[6] {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
        2 | 3 if bytes.len() >= 12 => (u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize, 12),
        v => return Err(format!("unsupported npy version {v}")),
    };
    let header = std::str::from_utf8(bytes.get(start..start + hlen).ok_or("truncated npy header")?)
        .map_err(|e| e.to_string())?;
    if field(header, "fortran_order")? != "False" {
        return Err("Fortran-order arrays are not supported".into());
    }
    let descr = field(header, "descr")?.trim_matches(|c| c == '\'' || c == '"');
    let shape: Vec<usize> = field(header, "shape")?
        .trim_matches(|c| c == '(' || c == ')')
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| s.parse().map_err(|_| format!("bad shape entry {s}")))
        .collect::<std::result::Result<_, _>>()?;
    let n = shape.iter().try_fold(1usize, |a, &d| a.checked_mul(d)).ok_or("the shape's size overflows")?;
    let item = match descr {
        "<f8" | "<i8" => 8,
        "<f4" | "<i4" | "<u4" => 4,
        "<u2" | "<i2" => 2,
        "|u1" | "|i1" | "|b1" => 1,
        d => return Err(format!("unsupported npy dtype {d}")),
    };
    // The data must be in the file before anything is allocated for it.
    let raw = &bytes[start + hlen..];
    let have = raw.len() / item;
    if have < n {
        return Err(format!("truncated data: {have} of {n} values"));
    }
    let raw = &raw[..n * item];
    let data: Vec<f32> = match descr {
        "<f4" => bytemuck::pod_collect_to_vec(raw),
        "<f8" => raw.chunks_exact(8).map(|b| f64::from_le_bytes(b.try_into().unwrap_or([0; 8])) as f32).collect(),
        "|u1" => raw.iter().map(|&b| b as f32).collect(),
        "|i1" => raw.iter().map(|&b| b as i8 as f32).collect(),
        "<u2" => raw.chunks_exact(2).map(|b| u16::from_le_bytes([b[0], b[1]]) as f32).collect(),
        "<i2" => raw.chunks_exact(2).map(|b| i16::from_le_bytes([b[0], b[1]]) as f32).collect(),
        "<i4" => raw.chunks_exact(4).map(|b| i32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f32).collect(),
        "<u4" => raw.chunks_exact(4).map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f32).collect(),
        "<i8" => raw.chunks_exact(8).map(|b| i64::from_le_bytes(b.try_into().unwrap_or([0; 8])) as f32).collect(),
        _ => raw.iter().map(|&b| (b != 0) as u8 as f32).collect(),
    };
    Tensor::new(&shape, data).map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn npy_round_trip() {
        for shape in [vec![], vec![3], vec![2, 3, 4]] {
            let t = Tensor::from_fn(&shape, |i| i as f32 * 0.5 - 1.0);
            let back = parse_npy(&npy_bytes(&t)).unwrap();
            assert_eq!(back, t);
        }
        assert!(parse_npy(b"not numpy at all").is_err());
    }
}
