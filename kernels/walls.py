"""Prescribed (kinematic) wall motion evaluated on the device (paper §2.1.6, §2.2.2).

Each wall particle belongs to a wall group; a group has a motion kind and a row of parameters.
"""

import warp as wp

wp.set_module_options({"enable_backward": False})

MOTION_STATIC = wp.constant(0)
MOTION_LINEAR = wp.constant(1)
MOTION_OSCILLATE = wp.constant(2)
MOTION_RING = wp.constant(3)
"""Ring-rigged group (warpgut.walls.RingMotion): prescribed_wall_motion leaves it at rest, and
ring_rigged_wall_motion then moves it."""
MOTION_PERISTALTIC = wp.constant(5)
"""A tube along x whose radius carries a travelling sine wave (warpgut.walls.PeristalticMotion)."""
MOTION_PERISTALTIC_TRAVELLING = wp.constant(6)
"""The same tube with particles riding the wave along x (wrapped into the period), velocity dh/dt e_r."""
MOTION_SAMPLED = wp.constant(4)
"""Mesh driven by time-sampled vertex positions (warpgut.walls.SampledMeshMotion): left at rest by
prescribed_wall_motion, moved by sampled_mesh_wall_motion."""


@wp.kernel
def prescribed_wall_motion(
    rest_x: wp.array(dtype=wp.vec3),
    group: wp.array(dtype=wp.int32),
    group_kind: wp.array(dtype=wp.int32),
    group_params: wp.array2d(dtype=float),
    rest_n: wp.array(dtype=wp.vec3),
    depth: wp.array(dtype=float),
    rest_area: wp.array(dtype=float),
    rest_volume: wp.array(dtype=float),
    stretch: int,
    stage_t: wp.array(dtype=wp.float64),
    # outputs
    x_out: wp.array(dtype=wp.vec3),
    v_out: wp.array(dtype=wp.vec3),
    n_out: wp.array(dtype=wp.vec3),
    area_out: wp.array(dtype=float),
    volume_out: wp.array(dtype=float),
):
    """Wall particle positions [m], velocities [m/s], normals into the fluid [-], surface areas [m^2] and volumes [m^3]
    at time t = stage_t[0] [s] from their rest positions and normals (rest_n; depth [m]: how far each lies behind the
    wall surface) and their rest areas and volumes. The areas and volumes scale with the stretch J of the wall surface
    (current over rest area) where the motion stretches it and stretch = 1 (the peristaltic material wall); else they
    keep their rest values.

    linear:      params (vx, vy, vz, t_start, t_stop): moves at v while t_start <= t < t_stop.
    oscillate:   params (ax, ay, az, omega, phase): x = x0 + a (sin(omega t + phase) - sin(phase)).
    peristaltic travelling: params (a, phi, k, c, y0, z0, x_lo): the same surface with particles riding the wave
                 (x = x_lo + (x0 - x_lo + c t) mod lambda, radius h + depth constant), velocity dh/dt e_r.
    peristaltic: params (a, phi, k, c, y0, z0): a tube along x about (y0, z0) whose surface radius is
                 h = a (1 + phi sin(k (x - c t))) (Shapiro, Jaffrin & Weinberg 1969): each particle sits at
                 radius h + depth in its rest direction e_r, moves radially with dh/dt, normal
                 n = (h_x e_x - e_r) / |.|; its rest sampling is the cylinder r = a, so the surface stretches by
                 J = (h / a) sqrt(1 + h_x^2).
    The other kinds keep the rest normal.
    """
    i = wp.tid()
    t = float(stage_t[0])
    g = group[i]
    kind = group_kind[g]
    x0 = rest_x[i]
    x = x0
    vel = wp.vec3(0.0)
    if kind == MOTION_LINEAR:
        u = wp.vec3(group_params[g, 0], group_params[g, 1], group_params[g, 2])
        t0 = group_params[g, 3]
        t1 = group_params[g, 4]
        tc = wp.clamp(t, t0, t1)
        x = x0 + (tc - t0) * u
        if t >= t0 and t < t1:
            vel = u
    elif kind == MOTION_OSCILLATE:
        a = wp.vec3(group_params[g, 0], group_params[g, 1], group_params[g, 2])
        omega = group_params[g, 3]
        phase = group_params[g, 4]
        x = x0 + (wp.sin(omega * t + phase) - wp.sin(phase)) * a
        vel = (omega * wp.cos(omega * t + phase)) * a
    n = rest_n[i]
    J = float(1.0)
    if kind == MOTION_PERISTALTIC_TRAVELLING:
        # the wave frame: x advances at c, wrapped into [x_lo, x_lo + lambda); r = h + depth is then constant
        a0 = group_params[g, 0]
        phi = group_params[g, 1]
        k = group_params[g, 2]
        c = group_params[g, 3]
        lam = 2.0 * wp.pi / k
        x_lo = group_params[g, 6]
        xs = x0[0] - x_lo + c * t
        xs = xs - lam * wp.floor(xs / lam)
        er = wp.vec3(0.0, x0[1] - group_params[g, 4], x0[2] - group_params[g, 5])
        er = er / wp.length(er)
        arg = k * x0[0]  # k (x - c t): the particle's phase of the wave never changes
        h = a0 * (1.0 + phi * wp.sin(arg))
        x = wp.vec3(x_lo + xs, group_params[g, 4], group_params[g, 5]) + (h + depth[i]) * er
        vel = (-a0 * phi * k * c * wp.cos(arg)) * er
        n = wp.normalize(wp.vec3(a0 * phi * k * wp.cos(arg), 0.0, 0.0) - er)
    if kind == MOTION_PERISTALTIC:
        a0 = group_params[g, 0]
        phi = group_params[g, 1]
        k = group_params[g, 2]
        c = group_params[g, 3]
        er = wp.vec3(0.0, x0[1] - group_params[g, 4], x0[2] - group_params[g, 5])
        er = er / wp.length(er)
        arg = k * (x0[0] - c * t)
        h = a0 * (1.0 + phi * wp.sin(arg))
        x = wp.vec3(x0[0], group_params[g, 4], group_params[g, 5]) + (h + depth[i]) * er
        vel = (-a0 * phi * k * c * wp.cos(arg)) * er
        hx = a0 * phi * k * wp.cos(arg)
        n = wp.normalize(wp.vec3(hx, 0.0, 0.0) - er)
        if stretch != 0:
            J = h / a0 * wp.sqrt(1.0 + hx * hx)
    x_out[i] = x
    v_out[i] = vel
    n_out[i] = n
    area_out[i] = J * rest_area[i]
    volume_out[i] = J * rest_volume[i]


@wp.kernel
def interpolate_ring_table(
    table_c: wp.array2d(dtype=float),
    table_rate: wp.array2d(dtype=float),
    table_base: wp.array(dtype=wp.int32),
    table_step: wp.float64,
    stage_t: wp.array(dtype=wp.float64),
    # outputs
    ring_c: wp.array(dtype=float),
    ring_c_rate: wp.array(dtype=float),
):
    """Ring contraction fractions [-] and their rates [1/s] at time t = stage_t[0] [s] from a table of ring states
    (warpgut.walls.RingMotion.ring_table) whose row k is the state at (table_base[0] + k) table_step [s]: with g =
    t / table_step, (1 - w) of row floor(g) - table_base[0] and w = g - floor(g) of the next, as ring_table
    interpolates on the host (in float64); one thread per ring."""
    i = wp.tid()
    g = stage_t[0] / table_step
    kg = wp.floor(g)
    row = int(kg) - table_base[0]
    weight = float(g - kg)
    ring_c[i] = (1.0 - weight) * table_c[row, i] + weight * table_c[row + 1, i]
    ring_c_rate[i] = (1.0 - weight) * table_rate[row, i] + weight * table_rate[row + 1, i]


@wp.kernel
def ring_rigged_wall_motion(
    rest_x: wp.array(dtype=wp.vec3),
    rig_lower: wp.array(dtype=wp.int32),
    rig_weight: wp.array(dtype=float),
    rig_radial: wp.array(dtype=wp.vec3),
    ring_c: wp.array(dtype=float),
    ring_c_rate: wp.array(dtype=float),
    # outputs
    x_out: wp.array(dtype=wp.vec3),
    v_out: wp.array(dtype=wp.vec3),
):
    """Points rigged to the antral rings (paper §2.2.2; warpgut.stomach.NodeRig): wall particles or mesh vertices,
    one thread per point (pass the rigged range, e.g. views wall_x[start:start + count]).

    rest_x: rest positions [m]; rig_lower: lower of the two nearest rings in the extended numbering (0 and R + 1
    are fixed virtual rings); rig_weight: weight w of ring lower + 1 [-]; rig_radial: offset of the (surface)
    point from the centreline, perpendicular to it [m]; ring_c: extended ring contraction fractions [-], shape
    [R + 2]; ring_c_rate: their time derivatives [1/s].
    x = rest - c radial [m] and v = -dc/dt radial [m/s], with c = (1 - w) ring_c[lower] + w ring_c[lower + 1].
    """
    i = wp.tid()
    k = rig_lower[i]
    w = rig_weight[i]
    c = (1.0 - w) * ring_c[k] + w * ring_c[k + 1]
    rate = (1.0 - w) * ring_c_rate[k] + w * ring_c_rate[k + 1]
    r = rig_radial[i]
    x_out[i] = rest_x[i] - c * r
    v_out[i] = -rate * r


@wp.func
def moved_surface_point(x: wp.array(dtype=wp.vec3), rest_x: wp.array(dtype=wp.vec3), rest_surface: wp.array(dtype=wp.vec3),
                        k: int) -> wp.vec3:
    """Where the surface point of wall particle k now is: its rest surface point moved by the particle's
    displacement (the layers behind a moving mesh wall move with their surface point)."""
    return rest_surface[k] + (x[k] - rest_x[k])


@wp.kernel
def surface_gather(
    node_face_start: wp.array(dtype=wp.int32),
    node_faces: wp.array(dtype=wp.int32),
    faces: wp.array(dtype=wp.vec3i),
    x: wp.array(dtype=wp.vec3),
    rest_x: wp.array(dtype=wp.vec3),
    rest_surface: wp.array(dtype=wp.vec3),
    # outputs
    n_out: wp.array(dtype=wp.vec3),
    area_out: wp.array(dtype=float),
):
    """Per-node sums over the triangles at each node of a moving mesh wall's surface (faces: node ids; node k's
    triangles node_faces[node_face_start[k] : node_face_start[k + 1]], in increasing order), whose nodes are the
    surface points of its first-layer particles (x, rest_x: current and rest positions [m]; rest_surface: rest
    surface points [m]): the faces' area vectors cross(p1 - p0, p2 - p0) [m^2] into n_out and a third of their areas
    [m^2] into area_out, for surface_normals_stretch. One thread per node, summing its faces in face order: no
    atomics, so the sums are the same on every device and every run."""
    k = wp.tid()
    n = wp.vec3(0.0)
    area = float(0.0)
    for q in range(node_face_start[k], node_face_start[k + 1]):
        f = faces[node_faces[q]]
        p0 = moved_surface_point(x, rest_x, rest_surface, f[0])
        cr = wp.cross(moved_surface_point(x, rest_x, rest_surface, f[1]) - p0,
                      moved_surface_point(x, rest_x, rest_surface, f[2]) - p0)
        n += cr
        area += wp.length(cr) / 6.0
    n_out[k] = n
    area_out[k] = area


@wp.kernel
def surface_normals_stretch(
    n_acc: wp.array(dtype=wp.vec3),
    area_acc: wp.array(dtype=float),
    rest_vertex_area: wp.array(dtype=float),
    n_surface: int,
    sign: float,
    rest_n: wp.array(dtype=wp.vec3),
    rest_area: wp.array(dtype=float),
    rest_volume: wp.array(dtype=float),
    stretch: int,
    # outputs
    n_out: wp.array(dtype=wp.vec3),
    area_out: wp.array(dtype=float),
    volume_out: wp.array(dtype=float),
):
    """Normals [-], areas [m^2] and volumes [m^3] of a moving mesh wall group whose first n_surface particles sit
    under the nodes of a triangle mesh (its surface; the layers behind follow in the same order, particle i
    belonging to node i mod n_surface), from surface_gather's sums at the current positions: the node's
    area-weighted normal, turned by sign (+1 or -1) to the fluid's side, and (stretch = 1) the rest area and volume
    times J = current over rest node area (rest_vertex_area [m^2]), so that particles bunched by a contraction
    share the surface they cover (stretch = 0: rest values). A node whose faces have (nearly) collapsed, the closed
    sphincter, keeps rest_n."""
    i = wp.tid()
    k = i % n_surface
    a = n_acc[k]
    L = wp.length(a)
    n = rest_n[i]
    if L > 6.0e-3 * rest_vertex_area[k]:  # |sum of area vectors| is 6 x the node area on a flat patch
        n = (sign / L) * a
    J = float(1.0)
    if stretch != 0 and rest_vertex_area[k] > 0.0:
        J = area_acc[k] / rest_vertex_area[k]
    n_out[i] = n
    area_out[i] = J * rest_area[i]
    volume_out[i] = J * rest_volume[i]


@wp.kernel
def sampled_mesh_wall_motion(
    face: wp.array(dtype=wp.vec3i),
    bary: wp.array(dtype=wp.vec3),
    rest_x: wp.array(dtype=wp.vec3),
    rest_p: wp.array(dtype=wp.vec3),
    p0: wp.array(dtype=wp.vec3),
    p1: wp.array(dtype=wp.vec3),
    alpha: float,
    inv_dt: float,
    # outputs
    x_out: wp.array(dtype=wp.vec3),
    v_out: wp.array(dtype=wp.vec3),
):
    """Wall particles embedded in a mesh whose vertices are given at sample times (a scene's time-sampled stomach
    points), one thread per particle of the group (pass views of the group's range).

    face: the mesh triangle (vertex indices) holding the particle's surface point, bary: its barycentric
    coordinates [-], rest_x: the particle's rest position [m], rest_p: the rest vertices [m]; p0, p1: the vertices
    [m] at the samples bracketing t, alpha in [0, 1] the fraction of the way, inv_dt = 1 / (t1 - t0) [1/s] (0
    outside the samples: the wall holds still).
    The particle moves with its surface point on the linearly interpolated triangle (the layers behind the
    surface with it, as the ring rig moves them), x = rest_x + sum b_i (p_i - rest_p_i), with
    v = sum b_i (p1_i - p0_i) inv_dt [m/s]; the normals and areas follow from the moved particles
    (surface_gather, surface_normals_stretch).
    """
    i = wp.tid()
    f = face[i]
    b = bary[i]
    q0 = (1.0 - alpha) * p0[f[0]] + alpha * p1[f[0]]
    q1 = (1.0 - alpha) * p0[f[1]] + alpha * p1[f[1]]
    q2 = (1.0 - alpha) * p0[f[2]] + alpha * p1[f[2]]
    vel = inv_dt * (b[0] * (p1[f[0]] - p0[f[0]]) + b[1] * (p1[f[1]] - p0[f[1]]) + b[2] * (p1[f[2]] - p0[f[2]]))
    surf0 = b[0] * rest_p[f[0]] + b[1] * rest_p[f[1]] + b[2] * rest_p[f[2]]
    x_out[i] = rest_x[i] + (b[0] * q0 + b[1] * q1 + b[2] * q2 - surf0)
    v_out[i] = vel
