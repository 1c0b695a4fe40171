//! Control paths: the set P(s) that the structural similarity S_xml compares.

use serde::{Deserialize, Serialize};

/// Stable 64-bit id of one control path.
///
/// A control path is the sequence of `class` and `resource-id` of a node and all its
/// ancestors up to its window root; text, content-desc, bounds and index are left out
/// because they change with content. The id is XXH3-64 (seed 0) of the canonical string
/// `class#resource-id/class#resource-id/...` (root first), so it is identical across
/// runs, machines and versions of sage (see docs/formats.md).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(transparent)]
pub struct ControlPathId(pub u64);

impl ControlPathId {
    /// The id of a canonical path string.
    pub fn of_canonical(canonical: &str) -> Self {
        ControlPathId(twox_hash::XxHash3_64::oneshot(canonical.as_bytes()))
    }
}

/// Appends one `class#resource-id` segment to a canonical path string.
pub fn push_segment(canonical: &mut String, class: &str, resource_id: &str) {
    if !canonical.is_empty() {
        canonical.push('/');
    }
    canonical.push_str(class);
    canonical.push('#');
    canonical.push_str(resource_id);
}

/// The set P(s) of a screen: distinct control-path ids, sorted ascending.
#[derive(Clone, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(transparent)]
pub struct ControlPathSet(Vec<ControlPathId>);

impl ControlPathSet {
    /// Builds a set from ids in any order, with duplicates.
    pub fn from_ids(mut ids: Vec<ControlPathId>) -> Self {
        ids.sort_unstable();
        ids.dedup();
        ControlPathSet(ids)
    }

    /// The ids, sorted ascending.
    pub fn ids(&self) -> &[ControlPathId] {
        &self.0
    }

    /// Number of distinct paths.
    pub fn len(&self) -> usize {
        self.0.len()
    }

    /// Whether the set is empty.
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }

    /// Whether `id` is in the set.
    pub fn contains(&self, id: ControlPathId) -> bool {
        self.0.binary_search(&id).is_ok()
    }

    /// |A ∩ B| by a linear merge of the two sorted lists.
    ///
    /// # Complexity
    /// O(|A| + |B|).
    pub fn intersection_len(&self, other: &Self) -> usize {
        let (a, b) = (&self.0, &other.0);
        let (mut i, mut j, mut n) = (0, 0, 0);
        while i < a.len() && j < b.len() {
            match a[i].cmp(&b[j]) {
                std::cmp::Ordering::Less => i += 1,
                std::cmp::Ordering::Greater => j += 1,
                std::cmp::Ordering::Equal => {
                    n += 1;
                    i += 1;
                    j += 1;
                }
            }
        }
        n
    }

    /// S_xml(s, s') = |P(s) ∩ P(s')| / |P(s) ∪ P(s')|; two empty sets have similarity 1.
    ///
    /// # Complexity
    /// O(|A| + |B|).
    pub fn jaccard(&self, other: &Self) -> f64 {
        let inter = self.intersection_len(other);
        let union = self.len() + other.len() - inter;
        if union == 0 {
            1.0
        } else {
            inter as f64 / union as f64
        }
    }
}
