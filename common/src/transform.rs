//! Affine transforms (object to world) as 4 × 4 matrices: points, directions and normals.

use glam::{DMat3, DMat4, DVec3, DVec4};

/// An invertible affine transform and its inverse.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transform {
    matrix: DMat4,
    inverse: DMat4,
}

impl Transform {
    pub const IDENTITY: Transform = Transform { matrix: DMat4::IDENTITY, inverse: DMat4::IDENTITY };

    /// From rows (row-major, as written in files). `None` unless the matrix
    /// is finite, affine (last row 0 0 0 1) and invertible.
    pub fn from_rows(rows: [[f64; 4]; 4]) -> Option<Transform> {
        Transform::from_matrix(DMat4::from_cols_array_2d(&rows).transpose())
    }

    pub fn from_matrix(matrix: DMat4) -> Option<Transform> {
        if !matrix.is_finite() || matrix.row(3) != DVec4::new(0.0, 0.0, 0.0, 1.0) {
            return None;
        }
        let det = matrix.determinant();
        if !(det.abs() > 1e-300) {
            return None;
        }
        let inverse = matrix.inverse();
        inverse.is_finite().then_some(Transform { matrix, inverse })
    }

    pub fn matrix(&self) -> DMat4 {
        self.matrix
    }

    /// Rows, row-major.
    pub fn rows(&self) -> [[f64; 4]; 4] {
        self.matrix.transpose().to_cols_array_2d()
    }

    /// `self` after `first` (applies `first`, then `self`).
    pub fn after(&self, first: &Transform) -> Transform {
        Transform { matrix: self.matrix * first.matrix, inverse: first.inverse * self.inverse }
    }

    pub fn point(&self, p: DVec3) -> DVec3 {
        self.matrix.transform_point3(p)
    }
    pub fn inverse_point(&self, p: DVec3) -> DVec3 {
        self.inverse.transform_point3(p)
    }
    pub fn vector(&self, v: DVec3) -> DVec3 {
        self.matrix.transform_vector3(v)
    }
    /// A normal, by the inverse transpose (not normalised).
    pub fn normal(&self, n: DVec3) -> DVec3 {
        DMat3::from_mat4(self.inverse).transpose() * n
    }
    /// Determinant of the linear part (negative: the transform mirrors).
    pub fn determinant(&self) -> f64 {
        DMat3::from_mat4(self.matrix).determinant()
    }
}
