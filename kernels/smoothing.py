"""Smoothing kernels, support radius 2h: the cubic spline (Monaghan 1992; in 3D and on a 2D surface), the cubic
spline with the gradient of Thomas & Couchman (1992), and the Wendland C2 kernel (Wendland 1995; Dehnen & Aly
2012), chosen per model by SPHParams.kernel."""

import warp as wp

wp.set_module_options({"enable_backward": False})

PI = wp.constant(3.14159265358979)
KERNEL_CUBIC = wp.constant(0)
KERNEL_WENDLAND_C2 = wp.constant(1)
KERNEL_CUBIC_TC = wp.constant(2)


@wp.func
def cubic_spline_w(r: float, h: float) -> float:
    """Kernel value W(r, h) [1/m^3] of the 3D cubic spline, sigma = 1 / (pi h^3)."""
    q = r / h
    sigma = 1.0 / (PI * h * h * h)
    if q < 1.0:
        return sigma * (1.0 - 1.5 * q * q + 0.75 * q * q * q)
    if q < 2.0:
        t = 2.0 - q
        return sigma * 0.25 * t * t * t
    return 0.0


@wp.func
def cubic_spline_dwdr(r: float, h: float) -> float:
    """Radial derivative dW/dr [1/m^4] of the 3D cubic spline (non-positive)."""
    q = r / h
    sigma = 1.0 / (PI * h * h * h * h)
    if q < 1.0:
        return sigma * (-3.0 * q + 2.25 * q * q)
    if q < 2.0:
        t = 2.0 - q
        return -sigma * 0.75 * t * t
    return 0.0


@wp.func
def thomas_couchman1992_dwdr(r: float, h: float) -> float:
    """dW/dr [1/m^4] of the 3D cubic spline with the gradient of Thomas & Couchman (1992): held at its extreme
    -1 / (pi h^4) for q < 2/3, so that two particles closer than 2h/3 still repel at full strength (the plain
    spline's gradient vanishes at r = 0, which lets disordered particles under pressure pair up)."""
    q = r / h
    if q < 2.0 / 3.0:
        return -1.0 / (PI * h * h * h * h)
    return cubic_spline_dwdr(r, h)


@wp.func
def wendland_c2_w(r: float, h: float) -> float:
    """Kernel value W(r, h) [1/m^3] of the 3D Wendland C2 kernel, support 2h: 21 / (16 pi h^3) (1 - q/2)^4 (2q + 1)
    (Dehnen & Aly 2012: no pairing instability at any neighbour count)."""
    q = r / h
    if q < 2.0:
        t = 1.0 - 0.5 * q
        t2 = t * t
        return 21.0 / (16.0 * PI * h * h * h) * t2 * t2 * (2.0 * q + 1.0)
    return 0.0


@wp.func
def wendland_c2_dwdr(r: float, h: float) -> float:
    """Radial derivative dW/dr [1/m^4] of the 3D Wendland C2 kernel: -5 q 21 / (16 pi h^4) (1 - q/2)^3."""
    q = r / h
    if q < 2.0:
        t = 1.0 - 0.5 * q
        return -5.0 * q * 21.0 / (16.0 * PI * h * h * h * h) * t * t * t
    return 0.0


@wp.func
def sph_w(r: float, h: float, kernel: int) -> float:
    """W(r, h) [1/m^3] of the model's kernel (KERNEL_CUBIC, KERNEL_WENDLAND_C2 or KERNEL_CUBIC_TC, whose value is
    the cubic spline's)."""
    if kernel == KERNEL_WENDLAND_C2:
        return wendland_c2_w(r, h)
    return cubic_spline_w(r, h)


@wp.func
def sph_dwdr(r: float, h: float, kernel: int) -> float:
    """dW/dr [1/m^4] of the model's kernel."""
    if kernel == KERNEL_WENDLAND_C2:
        return wendland_c2_dwdr(r, h)
    if kernel == KERNEL_CUBIC_TC:
        return thomas_couchman1992_dwdr(r, h)
    return cubic_spline_dwdr(r, h)


@wp.func
def sph_grad(r_ab: wp.vec3, r: float, h: float, kernel: int) -> wp.vec3:
    """Gradient with respect to x_a of the model's W(|x_a - x_b|, h) [1/m^4]; r_ab = x_a - x_b, r = |r_ab| > 0."""
    return r_ab * (sph_dwdr(r, h, kernel) / r)


@wp.func
def cubic_spline_w2d(s: float, h: float) -> float:
    """2D cubic spline W(s, h) [1/m^2], sigma = 10 / (7 pi h^2): weights wall nodes over a surface."""
    q = s / h
    sigma = 10.0 / (7.0 * PI * h * h)
    if q < 1.0:
        return sigma * (1.0 - 1.5 * q * q + 0.75 * q * q * q)
    if q < 2.0:
        t = 2.0 - q
        return sigma * 0.25 * t * t * t
    return 0.0


@wp.func
def min_image(r: wp.vec3, period: wp.vec3) -> wp.vec3:
    """Minimum-image separation [m] along the axes whose period (> 0) is set; other axes unchanged."""
    out = r
    for k in range(3):
        if period[k] > 0.0:
            out[k] = r[k] - period[k] * wp.round(r[k] / period[k])
    return out
