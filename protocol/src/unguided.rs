//! The unguided layout generator (§4.3.5, §4.6.1, Table 4.4): every action in every subnetwork,
//! one signed vector per pair of nodes inside each subnetwork, every pair of subnetworks connected.
//!
//! From `unguided = { subnetworks = N }` and the job's list of actions it generates:
//! - subnetworks `b1` … `bN`, each headed by its relay `bK`, with priority `unguided.priority`;
//! - in each, a copy `bK.<action>` of every listed action (a mirror's copy mirrors the copy of
//!   its twin in the same subnetwork);
//! - inside each subnetwork, one vector for every unordered pair of its nodes (the relay and
//!   its actions), with the evolved signed value `unguided.value` and activation
//!   `unguided.active`: the sign chooses the direction, so one signed vector covers both
//!   directions of a pair (§4.3.2). With 8 actions that is the complete mesh of 9 nodes,
//!   9·8/2 = 36 vectors (8 relay–action + 28 action–action), the count of Table 4.4;
//! - one vector of the same kind between every pair of relays: N(N−1)/2, 6 for 4 subnetworks;
//! - `root -> bK` for every subnetwork, fixed to magnitude 0 and active (as the root vectors
//!   of Fig. 4.13): every behaviour may start at t = 0, and the evolved vectors between the
//!   relays decide which waits for which. They add no genes.
//!
//! The job's own `vectors` and `resets` are kept and may name the generated nodes.

use crate::gene::GeneSpec;
use crate::network::ROOT;
use crate::network_spec::{default_active, NetworkSpec, SubnetworkSpec, UnguidedSpec, VectorSpec};

/// The explicit layout an unguided `spec` stands for (see the module doc).
/// An error is the reason; the layout reports it as `LayoutError::BadUnguided`.
pub fn expand(spec: &NetworkSpec, u: &UnguidedSpec) -> Result<NetworkSpec, String> {
    let bad = |m: String| Err(m);
    if u.subnetworks == 0 {
        return bad("needs at least 1 subnetwork, found 0".into());
    }
    if let Some(s) = spec.subnetworks.first() {
        return bad(format!(
            "an unguided layout generates its subnetworks; remove subnetwork `{}`",
            s.name
        ));
    }
    if let Some(a) = spec.actions.iter().find(|a| a.subnetwork.is_some()) {
        return bad(format!(
            "action `{}` names a subnetwork; an unguided layout puts every action in every subnetwork",
            a.name
        ));
    }
    let relays: Vec<String> = (1..=u.subnetworks).map(|k| format!("b{k}")).collect();
    let vector = |from: &str, to: &str, value: GeneSpec, active: GeneSpec| VectorSpec {
        from: from.to_string(),
        to: to.to_string(),
        value,
        active,
    };
    let mut out = spec.clone();
    out.unguided = None;
    out.actions.clear();
    out.vectors.clear();
    for b in &relays {
        out.vectors
            .push(vector(ROOT, b, GeneSpec::Fixed(0.0), default_active()));
    }
    for b in &relays {
        out.subnetworks.push(SubnetworkSpec {
            name: b.clone(),
            priority: u.priority,
            parent: None,
        });
        let mut nodes = vec![b.clone()];
        for a in &spec.actions {
            let mut copy = a.clone();
            copy.name = format!("{b}.{}", a.name);
            copy.subnetwork = Some(b.clone());
            if let Some(m) = &mut copy.mirror {
                m.of = format!("{b}.{}", m.of);
            }
            nodes.push(copy.name.clone());
            out.actions.push(copy);
        }
        for (i, from) in nodes.iter().enumerate() {
            for to in &nodes[i + 1..] {
                out.vectors.push(vector(from, to, u.value, u.active));
            }
        }
    }
    for (i, from) in relays.iter().enumerate() {
        for to in &relays[i + 1..] {
            out.vectors.push(vector(from, to, u.value, u.active));
        }
    }
    out.vectors.extend(spec.vectors.iter().cloned());
    Ok(out)
}
