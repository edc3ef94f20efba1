//! The paper's reward (Eq. 1) and its per-step obstacle state.

use super::args::{
    check_shape, floats_shaped, int_array, isometry_arg, labelled_cloud, to_numpy, value_error,
    weights_arg, ArrayPair, FloatArray,
};
use crate::features::{self, FeatureInput, FeatureParams, ObstacleFeatures};
use crate::frames;
use crate::reward::{self, RewardParams};
use numpy::IntoPyArray;
use pyo3::prelude::*;
use pyo3::types::PyDict;

fn reward_params(
    weights: &Bound<'_, PyAny>,
    safety_radius: f64,
    l1: f64,
    l2: f64,
) -> PyResult<RewardParams> {
    let p = RewardParams {
        weights: weights_arg(weights)?,
        safety_radius,
        l1,
        l2,
    };
    p.validate()?;
    Ok(p)
}

/// Eq. 1 of the paper: (reward, case) with case 0 goal, 1 unsafe, 2 free.
#[pyfunction]
#[pyo3(signature = (d_goal, joint_distances, weights, safety_radius, l1, l2))]
pub(super) fn piecewise_reward(
    d_goal: f64,
    joint_distances: &Bound<'_, PyAny>,
    weights: &Bound<'_, PyAny>,
    safety_radius: f64,
    l1: f64,
    l2: f64,
) -> PyResult<(f64, u8)> {
    let params = reward_params(weights, safety_radius, l1, l2)?;
    let d = floats_shaped(joint_distances, "joint_distances", &[Some(4)], &["4"])?;
    let v = d.values();
    let (r, c) = reward::piecewise_reward(d_goal, &[v[0], v[1], v[2], v[3]], &params)?;
    Ok((r, c as u8))
}

/// Eq. 1 over B environments: rewards (B,) float64 and cases (B,) uint8.
#[pyfunction]
#[pyo3(signature = (d_goal, joint_distances, weights, safety_radius, l1, l2))]
pub(super) fn piecewise_reward_batch<'py>(
    py: Python<'py>,
    d_goal: &Bound<'py, PyAny>,
    joint_distances: &Bound<'py, PyAny>,
    weights: &Bound<'py, PyAny>,
    safety_radius: f64,
    l1: f64,
    l2: f64,
) -> PyResult<ArrayPair<'py, f64, u8>> {
    let params = reward_params(weights, safety_radius, l1, l2)?;
    let g = floats_shaped(d_goal, "d_goal", &[None], &["B"])?;
    let b = g.shape[0];
    let d = floats_shaped(
        joint_distances,
        "joint_distances",
        &[Some(b), Some(4)],
        &["B", "4"],
    )?;
    let rows: Vec<[f64; 4]> = d
        .values()
        .chunks_exact(4)
        .map(|r| [r[0], r[1], r[2], r[3]])
        .collect();
    let gv = g.values();
    let (r, c) = py.detach(|| reward::piecewise_reward_batch(gv, &rows, &params))?;
    let c: Vec<u8> = c.into_iter().map(|c| c as u8).collect();
    Ok((r.into_pyarray(py), c.into_pyarray(py)))
}

fn feature_params(
    k_max: i64,
    weights: &Bound<'_, PyAny>,
    pad_value: f64,
) -> PyResult<FeatureParams> {
    if k_max < 1 {
        return Err(value_error(format!("k_max must be >= 1, got {k_max}")));
    }
    Ok(FeatureParams {
        k_max: k_max as usize,
        weights: weights_arg(weights)?,
        pad_value,
    })
}

/// The mate's link samples: shape `lead + (L, M, 3)`, at least one sample per link (`M` is
/// read as 1 when there are no links, so the kernel's row arithmetic stays defined).
fn mate_links_arg<'py>(obj: &Bound<'py, PyAny>, lead: &[usize]) -> PyResult<FloatArray<'py>> {
    let mut expected: Vec<Option<usize>> = lead.iter().map(|&d| Some(d)).collect();
    expected.extend([None, None, Some(3)]);
    let names: &[&str] = if lead.is_empty() {
        &["L", "M", "3"]
    } else {
        &["B", "L", "M", "3"]
    };
    let mut m = floats_shaped(obj, "mate_links", &expected, names)?;
    let k = lead.len();
    if m.shape[k] > 0 && m.shape[k + 1] == 0 {
        return Err(value_error(
            "mate_links must have at least one sample per link (M >= 1)",
        ));
    }
    m.shape[k + 1] = m.shape[k + 1].max(1);
    Ok(m)
}

fn joints_from(v: &[f64]) -> [[f64; 3]; 4] {
    let mut j = [[0.0; 3]; 4];
    for (row, src) in j.iter_mut().zip(v.chunks_exact(3)) {
        row.copy_from_slice(src);
    }
    j
}

/// Writes the features of `b` environments into a dict of arrays with leading shape `lead`.
fn features_dict<'py>(
    py: Python<'py>,
    feats: Vec<ObstacleFeatures>,
    lead: &[usize],
    k_max: usize,
) -> PyResult<Bound<'py, PyDict>> {
    let mut points = Vec::new();
    let mut distances = Vec::new();
    let mut d_min = Vec::new();
    let mut mask = Vec::new();
    let mut sources = Vec::new();
    let mut joint_min = Vec::new();
    let mut person_min = Vec::new();
    let mut mate_min = Vec::new();
    let mut counts = Vec::new();
    for f in feats {
        points.extend(f.points);
        distances.extend(f.distances);
        d_min.extend(f.d_min);
        mask.extend(f.mask);
        sources.extend(f.sources);
        joint_min.extend(f.joint_min_distances);
        person_min.extend(f.person_min_distances);
        mate_min.extend(f.mate_min_distances);
        counts.push(f.n_obstacles as i64);
    }
    let dims = |tail: &[usize]| -> Vec<usize> { lead.iter().chain(tail).copied().collect() };
    let d = PyDict::new(py);
    d.set_item("points", to_numpy(py, dims(&[k_max, 4, 3]), points)?)?;
    d.set_item("distances", to_numpy(py, dims(&[k_max, 4]), distances)?)?;
    d.set_item("d_min", to_numpy(py, dims(&[k_max]), d_min)?)?;
    d.set_item("mask", to_numpy(py, dims(&[k_max]), mask)?)?;
    d.set_item("sources", to_numpy(py, dims(&[k_max]), sources)?)?;
    d.set_item("joint_min_distances", to_numpy(py, dims(&[4]), joint_min)?)?;
    d.set_item(
        "person_min_distances",
        to_numpy(py, dims(&[4]), person_min)?,
    )?;
    d.set_item("mate_min_distances", to_numpy(py, dims(&[4]), mate_min)?)?;
    d.set_item("n_obstacles", to_numpy(py, dims(&[]), counts)?)?;
    Ok(d)
}

/// Where each environment's rows of the stacked cloud start and end: `offsets` (B + 1,)
/// rising from 0 to the cloud's `n` rows; one environment owns them all when it is None.
fn cloud_offsets(offsets: Option<&Bound<'_, PyAny>>, b: usize, n: usize) -> PyResult<Vec<i64>> {
    let Some(offsets) = offsets else {
        return Ok(vec![0, n as i64]);
    };
    let (offs, shape) = int_array(offsets, "offsets")?;
    check_shape("offsets", &shape, &[Some(b + 1)], &["B + 1"])?;
    let monotone = offs.first() == Some(&0)
        && offs.last() == Some(&(n as i64))
        && offs.windows(2).all(|w| w[0] <= w[1]);
    if !monotone {
        return Err(value_error(format!(
            "offsets must rise from 0 to the cloud's {n} rows, got {offs:?}"
        )));
    }
    Ok(offs)
}

/// The obstacle state of one step, or of B environments at once (see
/// `mldenv.geometry.obstacle_features` and `obstacle_features_batch`). Without `offsets`
/// the arguments are one environment's: `joints` (4, 3), `base_transforms` its (4, 4)
/// `base_transform`, `mate_links` (L, M, 3). With them every argument has a leading axis
/// B, the clouds are stacked in `cloud` and environment `b` owns rows
/// `offsets[b]..offsets[b + 1]`.
#[pyfunction]
#[pyo3(signature = (joints, base_transforms, cloud, labels, offsets, mate_links, k_max, weights, pad_value))]
#[allow(clippy::too_many_arguments)]
pub(super) fn obstacle_features<'py>(
    py: Python<'py>,
    joints: &Bound<'py, PyAny>,
    base_transforms: &Bound<'py, PyAny>,
    cloud: &Bound<'py, PyAny>,
    labels: &Bound<'py, PyAny>,
    offsets: Option<&Bound<'py, PyAny>>,
    mate_links: &Bound<'py, PyAny>,
    k_max: i64,
    weights: &Bound<'py, PyAny>,
    pad_value: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let params = feature_params(k_max, weights, pad_value)?;
    let batched = offsets.is_some();
    let (lead_shape, lead_names): (&[Option<usize>], &[&str]) = if batched {
        (&[None], &["B"])
    } else {
        (&[], &[])
    };
    let shaped = |tail: [usize; 2], names: [&'static str; 2]| {
        let expected: Vec<Option<usize>> =
            lead_shape.iter().copied().chain(tail.map(Some)).collect();
        let named: Vec<&str> = lead_names.iter().copied().chain(names).collect();
        (expected, named)
    };
    let (expected, named) = shaped([4, 3], ["4", "3"]);
    let j = floats_shaped(joints, "joints", &expected, &named)?;
    let b = if batched { j.shape[0] } else { 1 };
    let lead: &[usize] = if batched { &[b] } else { &[] };
    let bases = if batched {
        let (mut expected, named) = shaped([4, 4], ["4", "4"]);
        expected[0] = Some(b);
        let t = floats_shaped(base_transforms, "base_transforms", &expected, &named)?;
        t.values()
            .chunks_exact(16)
            .enumerate()
            .map(|(e, m)| {
                let mut mat = [0.0; 16];
                mat.copy_from_slice(m);
                frames::isometry_from_matrix(&mat)
                    .map_err(|err| value_error(format!("base_transforms[{e}]: {err}")))
            })
            .collect::<PyResult<Vec<_>>>()?
    } else {
        vec![isometry_arg(base_transforms, "base_transform")?]
    };
    let (c, labs) = labelled_cloud(cloud, labels)?;
    let offs = cloud_offsets(offsets, b, c.shape[0])?;
    let m = mate_links_arg(mate_links, lead)?;
    let (links, samples) = (m.shape[lead.len()], m.shape[lead.len() + 1]);
    let per = links * samples * 3;
    let (jv, cv, mv) = (j.values(), c.values(), m.values());
    let inputs: Vec<FeatureInput> = (0..b)
        .map(|e| {
            let (lo, hi) = (offs[e] as usize, offs[e + 1] as usize);
            FeatureInput {
                joints: joints_from(&jv[12 * e..12 * e + 12]),
                world_to_base: bases[e].inverse(),
                cloud: &cv[3 * lo..3 * hi],
                labels: &labs[lo..hi],
                mate_links: &mv[per * e..per * (e + 1)],
                samples_per_link: samples,
            }
        })
        .collect();
    let f = py.detach(|| features::obstacle_features_batch(&inputs, &params))?;
    features_dict(py, f, lead, params.k_max)
}
