//! Reads back the raw inputs and labels of a dataset directory written by [`crate::write_dataset`].

use crate::npy::read_f64;
use clearance_neural::encoding::RAW_COLUMNS;
use std::path::Path;

/// Raw inputs (`rows * RAW_COLUMNS`, CSV order), both distance labels and, when the set has
/// them (`clearance datagen --geometry mesh`), the mesh labels.
#[derive(Clone, Debug)]
pub struct Labelled {
    pub rows: usize,
    pub inputs: Vec<f64>,
    pub axis: Vec<f64>,
    pub surface: Vec<f64>,
    /// `mesh_distance.npy`: the mesh surface clearance (m), when the set has it.
    pub mesh: Option<Vec<f64>>,
}

impl Labelled {
    /// Reads `inputs.npy`, `axis_distance.npy`, `surface_distance.npy` and, when it is there,
    /// `mesh_distance.npy`, the first `limit` rows.
    pub fn read(dir: &Path, limit: Option<usize>) -> Result<Labelled, String> {
        let (shape, mut inputs) = read_f64(&dir.join("inputs.npy"))?;
        if shape.len() != 2 || shape[1] != RAW_COLUMNS {
            return Err(format!(
                "{}: shape {shape:?}, expected [rows, {RAW_COLUMNS}]",
                dir.join("inputs.npy").display()
            ));
        }
        let rows = shape[0].min(limit.unwrap_or(usize::MAX));
        inputs.truncate(rows * RAW_COLUMNS);
        let label = |name: &str| -> Result<Vec<f64>, String> {
            let path = dir.join(name);
            let (s, mut v) = read_f64(&path)?;
            if s != [shape[0]] {
                return Err(format!(
                    "{}: shape {s:?}, expected [{}]",
                    path.display(),
                    shape[0]
                ));
            }
            v.truncate(rows);
            Ok(v)
        };
        Ok(Labelled {
            rows,
            inputs,
            axis: label("axis_distance.npy")?,
            surface: label("surface_distance.npy")?,
            mesh: if dir.join("mesh_distance.npy").exists() {
                Some(label("mesh_distance.npy")?)
            } else {
                None
            },
        })
    }

    /// Raw row `i`.
    pub fn row(&self, i: usize) -> &[f64; RAW_COLUMNS] {
        self.inputs[i * RAW_COLUMNS..(i + 1) * RAW_COLUMNS]
            .try_into()
            .unwrap()
    }
}
