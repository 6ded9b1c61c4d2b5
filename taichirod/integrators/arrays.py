"""The Taichi ndarray types of the kernels' arguments (layout: `layout`)."""

import taichi as ti

VEC2 = ti.types.ndarray(dtype=ti.math.vec3, ndim=2)
VEC3 = ti.types.ndarray(dtype=ti.math.vec3, ndim=3)
INT2 = ti.types.ndarray(dtype=ti.i32, ndim=2)
SCA2 = ti.types.ndarray(dtype=ti.f64, ndim=2)
SCA3 = ti.types.ndarray(dtype=ti.f64, ndim=3)
