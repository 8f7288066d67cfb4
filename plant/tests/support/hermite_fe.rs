//! Independent finite-element reference for the vacuum (free-vibration) modes of the
//! flexible aircraft described in `docs/model.md` (sections 1-5 and 8).
//!
//! It shares no code with the Galerkin implementation it cross-checks: it reads the
//! data set's JSON itself and discretizes every beam with finite elements.
//!
//! Discretization of each beam i (axis p0(x) = root_i + e_x x, x in [0, L_i]):
//! - bending w(x) along e_z: cubic Hermite elements, DOFs (w, w') at every node;
//! - torsion phi(x) about e_x: QUADRATIC Lagrange elements (nodes at both ends and the
//!   midpoint of each element), chosen over linear ones because their eigenvalue error
//!   falls as h^4 (like the Hermite bending elements) instead of h^2;
//! - element boundaries at every section-table breakpoint, and also at the attachment
//!   stations of child beams and at lumped masses (concentrated forces and moments put
//!   kinks in w'' and phi' there; without these nodes the GTM's torsion-dominated modes
//!   converge only like h^0.6); each interval between two such points is split evenly,
//!   the beam's element budget `elements_per_beam` shared in proportion to the interval
//!   lengths (largest remainders, at least one element per interval, so a beam may get
//!   a few more elements than asked);
//! - the root DOFs w(0), w'(0), phi(0) are simply not created (clamped to the parent);
//! - every element is integrated with 5-point Gauss-Legendre (exact to degree 9; the
//!   integrands are at most degree 7: linear property times two cubics).
//!
//! Kinematics (first order): u = e_z w, theta_s = e_x phi - e_y w'; a child beam adds
//! u_p(s) + theta_p(s) x (p - p0_parent(s)) and theta_p(s), recursively; a lumped mass
//! at offset d moves with u + theta_s x d. The free aircraft adds six rigid DOFs
//! V = [v, omega] ahead of the elastic ones, with J_P = [I, -[p]x, P], G^ = [0, I, G].
//! Mass M = sum m J_P^T J_P + G^^T C^T diag(ix, iy, iz) C G^ over quadrature points
//! (plus lumped masses); stiffness K = sum int EI w''^2 + GJ phi'^2. The eigenvalues of
//! K x = lambda M x come from M = L L^T and the symmetric matrix L^-1 K L^-T.

#![allow(dead_code)] // each test binary uses only part of this support module

use nalgebra::{DMatrix, Matrix3, Vector3};
use serde_json::Value;

/// Options of the reference discretization.
pub struct FeOptions {
    /// Target number of elements on each beam (shared among its section intervals).
    pub elements_per_beam: usize,
    /// `true`: body axes fixed to ground, no rigid-body DOFs.
    pub clamped: bool,
}

/// Vacuum eigenvalues omega^2 (rad^2/s^2), ascending, of the data set given as JSON text.
/// `clamped = true`: the body axes are fixed to ground (no rigid-body DOFs) — used for a
/// single cantilever beam.
pub fn eigenvalues(data_json: &str, opts: &FeOptions) -> Result<Vec<f64>, String> {
    if opts.elements_per_beam == 0 {
        return Err("elements_per_beam must be at least 1".into());
    }
    let data: Value = serde_json::from_str(data_json).map_err(|e| format!("invalid JSON: {e}"))?;
    let mut beams = parse_beams(&data)?;
    let n_elastic = build_meshes(&mut beams, opts.elements_per_beam);
    let rigid = if opts.clamped { 0 } else { 6 };
    let n = rigid + n_elastic;
    let mut mass = DMatrix::<f64>::zeros(n, n);
    let mut stiff = DMatrix::<f64>::zeros(n, n);
    for i in 0..beams.len() {
        assemble_beam(&beams, i, rigid, &mut mass, &mut stiff)?;
    }
    generalized_eigenvalues(&stiff, &mass)
}

/// Same, as frequencies in Hz (sqrt(max(lambda, 0)) / 2 pi), ascending, rigid ones
/// included when free.
pub fn frequencies_hz(data_json: &str, opts: &FeOptions) -> Result<Vec<f64>, String> {
    let lambdas = eigenvalues(data_json, opts)?;
    Ok(lambdas.iter().map(|&l| l.max(0.0).sqrt() / (2.0 * std::f64::consts::PI)).collect())
}

// ---------------------------------------------------------------------------------------
// Data model and JSON reading
// ---------------------------------------------------------------------------------------

/// One row of a section table (x is the fraction of the beam length).
#[derive(Clone, Copy)]
struct Section {
    x: f64,
    m: f64,
    ix: f64,
    iy: f64,
    iz: f64,
    ei: f64,
    gj: f64,
    /// Centre of mass aft of the elastic axis (along -x body), m: cg_aft_of_ea times chord.
    cg_aft: f64,
}

/// A point mass rigidly attached at `x` metres along the beam, offset `offset` (body axes).
struct Lumped {
    x: f64,
    mass: f64,
    offset: Vector3<f64>,
}

/// One beam with its mesh and the position of its DOFs in the global vector.
struct Beam {
    name: String,
    parent: Option<usize>,
    station: f64,
    root: Vector3<f64>,
    /// Body -> component direction cosines; its rows are the beam axes in body components.
    c: Matrix3<f64>,
    length: f64,
    sections: Vec<Section>,
    lumped: Vec<Lumped>,
    /// Node stations (metres), nodes[0] = 0, last = length.
    nodes: Vec<f64>,
    /// Index (within the elastic DOFs) of this beam's first bending DOF.
    w_base: usize,
    /// Index (within the elastic DOFs) of this beam's first torsion DOF.
    t_base: usize,
}

impl Beam {
    /// Beam axis `k` (0 = x, 1 = y, 2 = z) in body components: row k of C.
    fn axis(&self, k: usize) -> Vector3<f64> {
        self.c.row(k).transpose()
    }
    /// Undeformed axis point at station x.
    fn p0(&self, x: f64) -> Vector3<f64> {
        self.root + self.axis(0) * x
    }
}

/// `obj[key]`, or an error naming the component and field.
fn field<'a>(obj: &'a Value, comp: &str, key: &str) -> Result<&'a Value, String> {
    obj.get(key).ok_or_else(|| format!("component '{comp}': missing field '{key}'"))
}

/// A finite number, or an error naming the component and field.
fn as_num(v: &Value, comp: &str, key: &str) -> Result<f64, String> {
    match v.as_f64() {
        Some(x) if x.is_finite() => Ok(x),
        _ => Err(format!("component '{comp}': field '{key}' is not a finite number")),
    }
}

/// `obj[key]` as a finite number.
fn num(obj: &Value, comp: &str, key: &str) -> Result<f64, String> {
    as_num(field(obj, comp, key)?, comp, key)
}

/// `row[key]` of a row of the table `table` as a finite number (error names `table[].key`).
fn row_num(row: &Value, comp: &str, table: &str, key: &str) -> Result<f64, String> {
    let label = format!("{table}[].{key}");
    let v = row.get(key).ok_or_else(|| format!("component '{comp}': missing field '{label}'"))?;
    as_num(v, comp, &label)
}

/// `obj[key]` as a 3-vector of numbers; errors name the field `label`.
fn vec3(obj: &Value, comp: &str, key: &str, label: &str) -> Result<Vector3<f64>, String> {
    let arr = obj
        .get(key)
        .ok_or_else(|| format!("component '{comp}': missing field '{label}'"))?
        .as_array()
        .filter(|a| a.len() == 3)
        .ok_or_else(|| format!("component '{comp}': field '{label}' is not an array of 3"))?;
    let mut out = Vector3::zeros();
    for (k, v) in arr.iter().enumerate() {
        out[k] = as_num(v, comp, label)?;
    }
    Ok(out)
}

/// Direction cosine matrix C = R1(phi) R2(theta) R3(psi) (3-2-1), angles in radians.
fn dcm(phi: f64, theta: f64, psi: f64) -> Matrix3<f64> {
    let (sf, cf) = phi.sin_cos();
    let (st, ct) = theta.sin_cos();
    let (sp, cp) = psi.sin_cos();
    let r1 = Matrix3::new(1.0, 0.0, 0.0, 0.0, cf, sf, 0.0, -sf, cf);
    let r2 = Matrix3::new(ct, 0.0, -st, 0.0, 1.0, 0.0, st, 0.0, ct);
    let r3 = Matrix3::new(cp, sp, 0.0, -sp, cp, 0.0, 0.0, 0.0, 1.0);
    r1 * r2 * r3
}

/// Reads the section table; x must run strictly upward from 0 to 1.
fn parse_sections(comp: &Value, name: &str) -> Result<Vec<Section>, String> {
    let rows = field(comp, name, "sections")?
        .as_array()
        .ok_or_else(|| format!("component '{name}': field 'sections' is not an array"))?;
    let mut out = Vec::with_capacity(rows.len());
    for r in rows {
        out.push(Section {
            x: row_num(r, name, "sections", "x")?,
            m: row_num(r, name, "sections", "m")?,
            ix: row_num(r, name, "sections", "ix")?,
            iy: row_num(r, name, "sections", "iy")?,
            iz: row_num(r, name, "sections", "iz")?,
            ei: row_num(r, name, "sections", "EI")?,
            gj: row_num(r, name, "sections", "GJ")?,
            cg_aft: match r.get("cg_aft_of_ea") {
                None => 0.0,
                Some(_) => {
                    row_num(r, name, "sections", "cg_aft_of_ea")? * row_num(r, name, "sections", "chord")?
                }
            },
        });
    }
    let ok_ends = out.len() >= 2
        && out[0].x == 0.0
        && out.last().is_some_and(|s| s.x == 1.0)
        && out.windows(2).all(|w| w[1].x > w[0].x);
    if !ok_ends {
        return Err(format!(
            "component '{name}': field 'sections' needs >= 2 rows with x rising from 0 to 1"
        ));
    }
    Ok(out)
}

/// Reads the lumped masses (missing field = none).
fn parse_lumped(comp: &Value, name: &str, length: f64) -> Result<Vec<Lumped>, String> {
    let Some(list) = comp.get("lumped") else {
        return Ok(Vec::new());
    };
    let rows =
        list.as_array().ok_or_else(|| format!("component '{name}': field 'lumped' is not an array"))?;
    let mut out = Vec::with_capacity(rows.len());
    for r in rows {
        let x = row_num(r, name, "lumped", "x")?;
        if !(0.0..=length).contains(&x) {
            return Err(format!("component '{name}': field 'lumped[].x' outside the beam"));
        }
        out.push(Lumped {
            x,
            mass: row_num(r, name, "lumped", "mass")?,
            offset: vec3(r, name, "offset", "lumped[].offset")?,
        });
    }
    Ok(out)
}

/// Reads one component; the parent is resolved later (index left as None).
fn parse_component(comp: &Value, index: usize) -> Result<Beam, String> {
    let name = comp
        .get("name")
        .and_then(Value::as_str)
        .ok_or_else(|| format!("component #{index}: missing string field 'name'"))?
        .to_string();
    let length = num(comp, &name, "length")?;
    if length <= 0.0 {
        return Err(format!("component '{name}': field 'length' must be positive"));
    }
    let euler = vec3(comp, &name, "euler_deg", "euler_deg")?.map(f64::to_radians);
    Ok(Beam {
        parent: None,
        station: 0.0,
        root: vec3(comp, &name, "root", "root")?,
        c: dcm(euler[0], euler[1], euler[2]),
        length,
        sections: parse_sections(comp, &name)?,
        lumped: parse_lumped(comp, &name, length)?,
        nodes: Vec::new(),
        w_base: 0,
        t_base: 0,
        name,
    })
}

/// Sets `parent` and `station` of beam `i` from its JSON object.
fn resolve_parent(beams: &mut [Beam], comp: &Value, i: usize) -> Result<(), String> {
    let name = beams[i].name.clone();
    let parent = field(comp, &name, "parent")?;
    if parent.is_null() {
        return Ok(());
    }
    let pname = parent
        .as_str()
        .ok_or_else(|| format!("component '{name}': field 'parent' is neither null nor a string"))?;
    let p = beams
        .iter()
        .position(|b| b.name == pname)
        .ok_or_else(|| format!("component '{name}': field 'parent' names unknown '{pname}'"))?;
    let station = num(comp, &name, "station")?;
    if !(0.0..=beams[p].length).contains(&station) {
        return Err(format!("component '{name}': field 'station' outside the parent '{pname}'"));
    }
    beams[i].parent = Some(p);
    beams[i].station = station;
    Ok(())
}

/// Reads all components and checks that the parent chains end (no cycles).
fn parse_beams(data: &Value) -> Result<Vec<Beam>, String> {
    let comps = data.get("components").and_then(Value::as_array).ok_or("missing array field 'components'")?;
    let mut beams = Vec::with_capacity(comps.len());
    for (k, c) in comps.iter().enumerate() {
        beams.push(parse_component(c, k)?);
    }
    if beams.is_empty() {
        return Err("field 'components' is empty".into());
    }
    for (i, c) in comps.iter().enumerate() {
        resolve_parent(&mut beams, c, i)?;
    }
    for i in 0..beams.len() {
        let mut cur = beams[i].parent;
        for _ in 0..=beams.len() {
            cur = match cur {
                Some(p) => beams[p].parent,
                None => break,
            };
        }
        if cur.is_some() {
            return Err(format!("component '{}': field 'parent' forms a cycle", beams[i].name));
        }
    }
    Ok(beams)
}

// ---------------------------------------------------------------------------------------
// Mesh, section properties and shape functions
// ---------------------------------------------------------------------------------------

/// Elements per section interval: `n` shared in proportion to the interval fractions
/// `fracs` (summing to 1) by largest remainders, at least one per interval.
fn element_counts(fracs: &[f64], n: usize) -> Vec<usize> {
    let ideal: Vec<f64> = fracs.iter().map(|f| f * n as f64).collect();
    let mut counts: Vec<usize> = ideal.iter().map(|v| (v.floor() as usize).max(1)).collect();
    let mut order: Vec<usize> = (0..fracs.len()).collect();
    order.sort_by(|&a, &b| {
        let ra = ideal[a] - counts[a] as f64;
        let rb = ideal[b] - counts[b] as f64;
        rb.total_cmp(&ra).then(a.cmp(&b))
    });
    // Flooring loses less than one element per interval, so one pass suffices.
    let missing = n.saturating_sub(counts.iter().sum());
    for &k in order.iter().take(missing) {
        counts[k] += 1;
    }
    counts
}

/// Stations (metres, ascending) that must be element boundaries on beam i: the
/// section-table breakpoints, the attachment stations of its children and its lumped
/// masses (concentrated loads put kinks in w'' and phi' there). Points closer than
/// 1e-9 L merge.
fn breakpoints(beams: &[Beam], i: usize) -> Vec<f64> {
    let b = &beams[i];
    let mut pts: Vec<f64> = b.sections.iter().map(|s| s.x * b.length).collect();
    pts.extend(beams.iter().filter(|c| c.parent == Some(i)).map(|c| c.station));
    pts.extend(b.lumped.iter().map(|l| l.x));
    pts.sort_by(f64::total_cmp);
    pts.dedup_by(|a, z| (*a - *z).abs() <= 1e-9 * b.length);
    if let Some(last) = pts.last_mut() {
        *last = b.length; // a merged tip point keeps the exact length
    }
    pts
}

/// Builds every beam's nodes and DOF offsets; returns the number of elastic DOFs.
/// Per beam: 2 bending DOFs and 2 torsion DOFs per element (root node clamped).
fn build_meshes(beams: &mut [Beam], n: usize) -> usize {
    let mut next = 0;
    for i in 0..beams.len() {
        let pts = breakpoints(beams, i);
        let b = &mut beams[i];
        let fracs: Vec<f64> = pts.windows(2).map(|w| (w[1] - w[0]) / b.length).collect();
        let counts = element_counts(&fracs, n);
        let mut nodes = vec![0.0];
        for (k, &c) in counts.iter().enumerate() {
            let (a, z) = (pts[k], pts[k + 1]);
            nodes.extend((1..c).map(|j| a + (z - a) * j as f64 / c as f64));
            nodes.push(z);
        }
        let ne = nodes.len() - 1;
        b.nodes = nodes;
        b.w_base = next;
        b.t_base = next + 2 * ne;
        next += 4 * ne;
    }
    next
}

/// Section properties at station x (metres), linearly interpolated over the table.
fn properties(b: &Beam, x: f64) -> Section {
    let f = (x / b.length).clamp(0.0, 1.0);
    let s = &b.sections;
    let k = s.windows(2).position(|w| f <= w[1].x).unwrap_or(s.len() - 2);
    let (a, z) = (s[k], s[k + 1]);
    let t = (f - a.x) / (z.x - a.x);
    let lerp = |u: f64, v: f64| u + (v - u) * t;
    Section {
        x: f,
        m: lerp(a.m, z.m),
        ix: lerp(a.ix, z.ix),
        iy: lerp(a.iy, z.iy),
        iz: lerp(a.iz, z.iz),
        ei: lerp(a.ei, z.ei),
        gj: lerp(a.gj, z.gj),
        cg_aft: lerp(a.cg_aft, z.cg_aft),
    }
}

/// Index of the element of `b` that contains station x.
fn locate(b: &Beam, x: f64) -> usize {
    let ne = b.nodes.len() - 1;
    b.nodes[1..ne].partition_point(|&node| node < x)
}

/// Global elastic DOFs of element e's bending shape functions (None = clamped root).
fn bend_dofs(b: &Beam, e: usize) -> [Option<usize>; 4] {
    let node = |k: usize, j: usize| (k > 0).then(|| b.w_base + 2 * (k - 1) + j);
    [node(e, 0), node(e, 1), node(e + 1, 0), node(e + 1, 1)]
}

/// Global elastic DOFs of element e's torsion shape functions (None = clamped root).
fn tors_dofs(b: &Beam, e: usize) -> [Option<usize>; 3] {
    let node = |t: usize| (t > 0).then(|| b.t_base + t - 1);
    [node(2 * e), node(2 * e + 1), node(2 * e + 2)]
}

/// Cubic Hermite functions on an element of length h at xi in [0, 1]:
/// (values, d/dx, d2/dx2) for the DOFs (w_a, w'_a, w_b, w'_b).
fn hermite(xi: f64, h: f64) -> ([f64; 4], [f64; 4], [f64; 4]) {
    let (x2, x3) = (xi * xi, xi * xi * xi);
    let val = [1.0 - 3.0 * x2 + 2.0 * x3, h * (xi - 2.0 * x2 + x3), 3.0 * x2 - 2.0 * x3, h * (x3 - x2)];
    let d1 = [
        (-6.0 * xi + 6.0 * x2) / h,
        1.0 - 4.0 * xi + 3.0 * x2,
        (6.0 * xi - 6.0 * x2) / h,
        3.0 * x2 - 2.0 * xi,
    ];
    let d2 = [
        (-6.0 + 12.0 * xi) / (h * h),
        (-4.0 + 6.0 * xi) / h,
        (6.0 - 12.0 * xi) / (h * h),
        (6.0 * xi - 2.0) / h,
    ];
    (val, d1, d2)
}

/// Quadratic Lagrange functions (nodes xi = 0, 1/2, 1) on an element of length h:
/// (values, d/dx).
fn lagrange2(xi: f64, h: f64) -> ([f64; 3], [f64; 3]) {
    let val = [(1.0 - xi) * (1.0 - 2.0 * xi), 4.0 * xi * (1.0 - xi), xi * (2.0 * xi - 1.0)];
    let d1 = [(4.0 * xi - 3.0) / h, (4.0 - 8.0 * xi) / h, (4.0 * xi - 1.0) / h];
    (val, d1)
}

/// Five-point Gauss-Legendre rule on [0, 1]: (abscissa, weight) pairs.
fn gauss5() -> [(f64, f64); 5] {
    const X: [f64; 5] = [
        -0.906_179_845_938_664,
        -0.538_469_310_105_683_1,
        0.0,
        0.538_469_310_105_683_1,
        0.906_179_845_938_664,
    ];
    const W: [f64; 5] = [
        0.236_926_885_056_189_1,
        0.478_628_670_499_366_5,
        0.568_888_888_888_888_9,
        0.478_628_670_499_366_5,
        0.236_926_885_056_189_1,
    ];
    let mut out = [(0.0, 0.0); 5];
    for k in 0..5 {
        out[k] = (0.5 * (X[k] + 1.0), 0.5 * W[k]);
    }
    out
}

// ---------------------------------------------------------------------------------------
// Kinematics and assembly
// ---------------------------------------------------------------------------------------

/// Sparse columns of a 3 x N_e matrix: (elastic DOF, column).
type Cols = Vec<(usize, Vector3<f64>)>;

/// Adds to `trans` / `rot` the elastic columns of P and G of the material point p that is
/// rigidly attached to the section at station x of beam i, including every ancestor's
/// motion (u += u_p(s) + theta_p(s) x (p - p0_p(s)), theta += theta_p(s)).
fn point_kinematics(beams: &[Beam], i: usize, x: f64, p: &Vector3<f64>, trans: &mut Cols, rot: &mut Cols) {
    let b = &beams[i];
    let (ex, ey, ez) = (b.axis(0), b.axis(1), b.axis(2));
    let arm = p - b.p0(x);
    let e = locate(b, x);
    let (xa, h) = (b.nodes[e], b.nodes[e + 1] - b.nodes[e]);
    let xi = (x - xa) / h;
    let (hw, hd, _) = hermite(xi, h);
    for (k, dof) in bend_dofs(b, e).into_iter().enumerate() {
        if let Some(d) = dof {
            let theta = -ey * hd[k];
            trans.push((d, ez * hw[k] + theta.cross(&arm)));
            rot.push((d, theta));
        }
    }
    let (lv, _) = lagrange2(xi, h);
    for (k, dof) in tors_dofs(b, e).into_iter().enumerate() {
        if let Some(d) = dof {
            let theta = ex * lv[k];
            trans.push((d, theta.cross(&arm)));
            rot.push((d, theta));
        }
    }
    if let Some(parent) = b.parent {
        point_kinematics(beams, parent, b.station, p, trans, rot);
    }
}

/// Full-vector columns of J_P (translation) and G^ (rotation) of point p, given its
/// elastic columns; `rigid` = 6 adds [I, -[p]x] and [0, I], 0 adds nothing.
fn jacobians(p: &Vector3<f64>, trans: &Cols, rot: &Cols, rigid: usize) -> (Cols, Cols) {
    let mut j = Vec::with_capacity(trans.len() + rigid);
    let mut g = Vec::with_capacity(rot.len() + rigid);
    if rigid == 6 {
        for k in 0..3 {
            let ek = Vector3::ith(k, 1.0);
            j.push((k, ek));
            j.push((3 + k, ek.cross(p))); // column k of -[p]x: omega = e_k gives e_k x p
            g.push((3 + k, ek));
        }
    }
    j.extend(trans.iter().map(|&(d, v)| (d + rigid, v)));
    g.extend(rot.iter().map(|&(d, v)| (d + rigid, v)));
    (j, g)
}

/// mass += m J^T J + G^T I G for sparse column lists (duplicated indices add up).
fn add_point_mass(mass: &mut DMatrix<f64>, m: f64, j: &Cols, inertia: &Matrix3<f64>, g: &Cols) {
    for &(a, ja) in j {
        for &(c, jc) in j {
            mass[(a, c)] += m * ja.dot(&jc);
        }
    }
    for &(a, ga) in g {
        let iga = inertia * ga;
        for &(c, gc) in g {
            mass[(a, c)] += iga.dot(&gc);
        }
    }
}

/// Adds beam i's distributed mass and stiffness and its lumped masses.
fn assemble_beam(
    beams: &[Beam],
    i: usize,
    rigid: usize,
    mass: &mut DMatrix<f64>,
    stiff: &mut DMatrix<f64>,
) -> Result<(), String> {
    let b = &beams[i];
    let no_inertia = Matrix3::zeros();
    for e in 0..b.nodes.len() - 1 {
        let (xa, h) = (b.nodes[e], b.nodes[e + 1] - b.nodes[e]);
        for (xi, w) in gauss5() {
            let x = xa + xi * h;
            let s = properties(b, x);
            // The section's mass at its centre of mass, cg_aft behind the axis; its own
            // torsional inertia is ix less the offset mass's m d^2.
            let p = b.p0(x) - Vector3::x() * s.cg_aft;
            let (mut trans, mut rot) = (Cols::new(), Cols::new());
            point_kinematics(beams, i, x, &p, &mut trans, &mut rot);
            let (j, g) = jacobians(&p, &trans, &rot, rigid);
            let ix = s.ix - s.m * s.cg_aft * s.cg_aft;
            let inertia = b.c.transpose() * Matrix3::from_diagonal(&Vector3::new(ix, s.iy, s.iz)) * b.c;
            add_point_mass(mass, s.m * w * h, &j, &(inertia * (w * h)), &g);
            add_element_stiffness(b, e, xi, w * h, &s, rigid, stiff);
        }
    }
    for l in &b.lumped {
        if l.mass < 0.0 {
            return Err(format!("component '{}': field 'lumped[].mass' is negative", b.name));
        }
        let p = b.p0(l.x) + l.offset;
        let (mut trans, mut rot) = (Cols::new(), Cols::new());
        point_kinematics(beams, i, l.x, &p, &mut trans, &mut rot);
        let (j, _) = jacobians(&p, &trans, &rot, rigid);
        add_point_mass(mass, l.mass, &j, &no_inertia, &Vec::new());
    }
    Ok(())
}

/// Adds one quadrature point (weight dx) of EI w''^2 + GJ phi'^2 on element e.
fn add_element_stiffness(
    b: &Beam,
    e: usize,
    xi: f64,
    dx: f64,
    s: &Section,
    rigid: usize,
    stiff: &mut DMatrix<f64>,
) {
    let h = b.nodes[e + 1] - b.nodes[e];
    let (_, _, hdd) = hermite(xi, h);
    let (_, ld) = lagrange2(xi, h);
    let bend: Vec<(usize, f64)> =
        bend_dofs(b, e).into_iter().zip(hdd).filter_map(|(d, v)| d.map(|d| (d + rigid, v))).collect();
    let tors: Vec<(usize, f64)> =
        tors_dofs(b, e).into_iter().zip(ld).filter_map(|(d, v)| d.map(|d| (d + rigid, v))).collect();
    for (list, rigidity) in [(&bend, s.ei), (&tors, s.gj)] {
        for &(a, va) in list {
            for &(c, vc) in list {
                stiff[(a, c)] += rigidity * dx * va * vc;
            }
        }
    }
}

/// Eigenvalues of K x = lambda M x, ascending: M = L L^T, eig(L^-1 K L^-T).
fn generalized_eigenvalues(k: &DMatrix<f64>, m: &DMatrix<f64>) -> Result<Vec<f64>, String> {
    let chol = m
        .clone()
        .cholesky()
        .ok_or("mass matrix is not positive definite (zero mass or inertia somewhere?)")?;
    let l = chol.l();
    let lk = l.solve_lower_triangular(k).ok_or("singular Cholesky factor of the mass matrix")?;
    let a = l.solve_lower_triangular(&lk.transpose()).ok_or("singular Cholesky factor of the mass matrix")?;
    let sym = (&a + a.transpose()) * 0.5;
    let mut ev: Vec<f64> = sym.symmetric_eigenvalues().iter().copied().collect();
    ev.sort_by(f64::total_cmp);
    Ok(ev)
}
