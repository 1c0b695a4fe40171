//! BM25 retrieval of priors by goal.

use std::collections::HashMap;

use crate::lexicon;
use crate::prior::Prior;

/// Settings of the [`Retriever`].
#[derive(Clone, Debug, PartialEq)]
pub struct RetrieverConfig {
    /// BM25 term-frequency saturation k1 (default 1.2).
    pub k1: f64,
    /// BM25 length normalisation b (default 0.75).
    pub b: f64,
    /// Fold UI synonyms together before indexing and querying ([`lexicon::normalize`]),
    /// so that "Open Preferences" finds "Go to Settings" (default true).
    pub synonyms: bool,
    /// How many times the goal's terms count relative to the step texts' (default 3):
    /// a query is a goal, so goal words are the strongest evidence.
    pub goal_weight: u32,
    /// Give priors with the same goal text the same score, the best among them, and
    /// return them together in file order (default true). Several paths to one endpoint
    /// share its goal: a goal query cannot tell them apart, and their step texts, which
    /// differ, would otherwise order them by chance.
    pub group_goals: bool,
}

impl Default for RetrieverConfig {
    fn default() -> Self {
        RetrieverConfig {
            k1: 1.2,
            b: 0.75,
            synonyms: true,
            goal_weight: 3,
            group_goals: true,
        }
    }
}

/// One retrieved prior.
#[derive(Clone, Debug, PartialEq)]
pub struct Hit {
    /// Position of the prior in the slice the retriever was built from.
    pub index: usize,
    /// Its id.
    pub id: String,
    /// BM25 score (higher is better); with [`RetrieverConfig::group_goals`], the best
    /// score among the priors with this prior's goal.
    pub score: f64,
}

/// Words too common in goals and step texts to carry meaning.
const STOPWORDS: &[&str] = &[
    "a", "an", "the", "to", "of", "on", "in", "into", "and", "then", "for", "at", "it", "is", "i",
    "want", "please", "screen", "my",
];

fn is_cjk(c: char) -> bool {
    matches!(c as u32, 0x3400..=0x4DBF | 0x4E00..=0x9FFF | 0xF900..=0xFAFF | 0x3040..=0x30FF | 0xAC00..=0xD7AF)
}

/// Splits text into index terms: lower-cased alphanumeric words (minus a few stopwords)
/// and, for CJK text, every character and every pair of adjacent characters.
pub fn tokenize(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut word = String::new();
    let mut prev_cjk: Option<char> = None;
    let flush = |word: &mut String, out: &mut Vec<String>| {
        if !word.is_empty() {
            if !STOPWORDS.contains(&word.as_str()) {
                out.push(std::mem::take(word));
            }
            word.clear();
        }
    };
    for c in text.chars() {
        if is_cjk(c) {
            flush(&mut word, &mut out);
            out.push(c.to_string());
            if let Some(p) = prev_cjk {
                out.push(format!("{p}{c}"));
            }
            prev_cjk = Some(c);
        } else {
            prev_cjk = None;
            if c.is_alphanumeric() {
                word.extend(c.to_lowercase());
            } else {
                flush(&mut word, &mut out);
            }
        }
    }
    flush(&mut word, &mut out);
    out
}

/// A BM25 index over priors (goal and step texts).
///
/// ```
/// use sage_prior::{Prior, Retriever};
/// let p = |id: &str, goal: &str| Prior::new(id.into(), goal.into(), vec![], "app".into(), "g".into());
/// let priors = [p("a", "Open Notifications in Settings"), p("b", "Search for \"pizza\" in Home")];
/// let r = Retriever::new(&priors);
/// let hits = r.search("go to alerts in preferences", 1);
/// assert_eq!(hits[0].id, "a");
/// ```
#[derive(Clone, Debug)]
pub struct Retriever {
    config: RetrieverConfig,
    ids: Vec<String>,
    doc_len: Vec<f64>,
    avg_len: f64,
    /// term -> (doc, term frequency), docs ascending.
    postings: HashMap<String, Vec<(u32, u32)>>,
    /// doc -> the first doc with the same goal text (its goal group).
    group_of: Vec<u32>,
}

impl Retriever {
    /// Indexes `priors` with the default settings.
    pub fn new(priors: &[Prior]) -> Self {
        Self::with_config(priors, RetrieverConfig::default())
    }

    fn terms(&self, text: &str) -> Vec<String> {
        terms_with(&self.config, text)
    }

    /// Indexes `priors` with `config`.
    ///
    /// # Complexity
    /// O(total text length).
    pub fn with_config(priors: &[Prior], config: RetrieverConfig) -> Self {
        let mut r = Retriever {
            config,
            ids: Vec::with_capacity(priors.len()),
            doc_len: Vec::with_capacity(priors.len()),
            avg_len: 0.0,
            postings: HashMap::new(),
            group_of: Vec::with_capacity(priors.len()),
        };
        let mut first_of_goal: HashMap<&str, u32> = HashMap::new();
        for (d, p) in priors.iter().enumerate() {
            r.group_of
                .push(*first_of_goal.entry(p.goal.as_str()).or_insert(d as u32));
            let mut tf: HashMap<String, u32> = HashMap::new();
            let mut len = 0u32;
            for t in r.terms(&p.goal) {
                *tf.entry(t).or_insert(0) += r.config.goal_weight;
                len += r.config.goal_weight;
            }
            for t in r.terms(&p.text) {
                *tf.entry(t).or_insert(0) += 1;
                len += 1;
            }
            let mut tf: Vec<_> = tf.into_iter().collect();
            tf.sort_unstable();
            for (t, n) in tf {
                r.postings.entry(t).or_default().push((d as u32, n));
            }
            r.ids.push(p.id.clone());
            r.doc_len.push(f64::from(len));
        }
        r.avg_len = if r.doc_len.is_empty() {
            1.0
        } else {
            (r.doc_len.iter().sum::<f64>() / r.doc_len.len() as f64).max(1.0)
        };
        r
    }

    /// Number of indexed priors.
    pub fn len(&self) -> usize {
        self.ids.len()
    }

    /// Whether nothing is indexed.
    pub fn is_empty(&self) -> bool {
        self.ids.is_empty()
    }

    /// The BM25 score of every indexed prior for `goal`, in index order (0 for a prior
    /// that shares no term with it). With [`RetrieverConfig::group_goals`], priors with
    /// the same goal text get the same score: the best among them.
    ///
    /// # Complexity
    /// O(n + sum of the posting-list lengths of the query terms).
    pub fn scores(&self, goal: &str) -> Vec<f64> {
        let n = self.ids.len();
        let mut scores = vec![0.0f64; n];
        let mut terms = self.terms(goal);
        terms.sort_unstable();
        terms.dedup();
        for t in &terms {
            let Some(list) = self.postings.get(t) else {
                continue;
            };
            let df = list.len() as f64;
            let idf = ((n as f64 - df + 0.5) / (df + 0.5) + 1.0).ln();
            for &(d, tf) in list {
                let tf = f64::from(tf);
                let norm = self.config.k1
                    * (1.0 - self.config.b
                        + self.config.b * self.doc_len[d as usize] / self.avg_len);
                scores[d as usize] += idf * tf * (self.config.k1 + 1.0) / (tf + norm);
            }
        }
        if self.config.group_goals {
            // A group's first doc comes before its other members, so one pass collects
            // each group's best into its first doc and a second hands it out.
            for d in 0..n {
                let g = self.group_of[d] as usize;
                if g != d {
                    scores[g] = scores[g].max(scores[d]);
                }
            }
            for d in 0..n {
                let g = self.group_of[d] as usize;
                if g != d {
                    scores[d] = scores[g];
                }
            }
        }
        scores
    }

    /// The `k` best priors for `goal`, best first; equal scores in index order, with
    /// [`RetrieverConfig::group_goals`] the priors of one goal together (in index
    /// order: the shortest path first, as [`crate::build_priors`] writes them). Priors
    /// sharing no term with the goal are not returned.
    ///
    /// # Complexity
    /// O(n + sum of the posting-list lengths of the query terms + m log m) for the m
    /// priors with a positive score.
    pub fn search(&self, goal: &str, k: usize) -> Vec<Hit> {
        let scores = self.scores(goal);
        let mut hits: Vec<(u32, f64)> = scores
            .iter()
            .enumerate()
            .filter(|(_, s)| **s > 0.0)
            .map(|(d, s)| (d as u32, *s))
            .collect();
        let group = |d: u32| {
            if self.config.group_goals {
                self.group_of[d as usize]
            } else {
                d
            }
        };
        hits.sort_unstable_by(|a, b| {
            b.1.total_cmp(&a.1)
                .then(group(a.0).cmp(&group(b.0)))
                .then(a.0.cmp(&b.0))
        });
        hits.truncate(k);
        hits.into_iter()
            .map(|(d, score)| Hit {
                index: d as usize,
                id: self.ids[d as usize].clone(),
                score,
            })
            .collect()
    }

    /// Index of the first prior with the same goal text as prior `index` (itself when
    /// it is the first, or out of range).
    pub fn goal_group(&self, index: usize) -> usize {
        self.group_of.get(index).map_or(index, |g| *g as usize)
    }
}

fn terms_with(config: &RetrieverConfig, text: &str) -> Vec<String> {
    if config.synonyms {
        tokenize(&lexicon::normalize(text))
    } else {
        tokenize(text)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tokenizes_words_and_cjk_bigrams() {
        assert_eq!(tokenize("Open the Wi-Fi screen"), ["open", "wi", "fi"]);
        assert_eq!(
            tokenize("打开设置"),
            ["打", "开", "打开", "设", "开设", "置", "设置"]
        );
    }

    #[test]
    fn priors_of_one_goal_score_alike_and_come_together_in_file_order() {
        let p = |id: &str, goal: &str, text: &str| {
            let mut p = Prior::new(id.into(), goal.into(), vec![], "app".into(), "g".into());
            p.text = text.into();
            p
        };
        let priors = [
            p("x", "Open Display in Settings", "display"),
            p("a0", "Open Dark mode in Display", "short"),
            p(
                "a1",
                "Open Dark mode in Display",
                "dark dark mode night mode",
            ),
        ];
        let r = Retriever::new(&priors);
        let hits = r.search("night mode", 3);
        let ids: Vec<_> = hits.iter().map(|h| h.id.as_str()).collect();
        assert_eq!(ids, ["a0", "a1"]);
        assert_eq!(hits[0].score, hits[1].score);
        assert_eq!(
            (r.goal_group(2), r.goal_group(0), r.goal_group(9)),
            (1, 0, 9)
        );
        let ungrouped = Retriever::with_config(
            &priors,
            RetrieverConfig {
                group_goals: false,
                ..RetrieverConfig::default()
            },
        );
        let hits = ungrouped.search("night mode", 3);
        assert_eq!(
            hits[0].id, "a1",
            "its step text has more of the query's words"
        );
        assert!(hits[0].score > hits[1].score);
    }

    #[test]
    fn ranks_by_bm25_and_respects_k() {
        let p = |id: &str, goal: &str| {
            Prior::new(id.into(), goal.into(), vec![], "app".into(), "g".into())
        };
        let priors = [
            p("a", "Open Dark mode in Display"),
            p("b", "Open Display in Settings"),
            p("c", "Open Wallpaper"),
        ];
        let r = Retriever::new(&priors);
        let hits = r.search("night mode", 3);
        assert_eq!(hits.len(), 1);
        assert_eq!(hits[0].id, "a");
        let hits = r.search("display", 1);
        assert_eq!(hits.len(), 1);
        assert!(r.search("zebra", 5).is_empty());
        let plain = Retriever::with_config(
            &priors,
            RetrieverConfig {
                synonyms: false,
                ..RetrieverConfig::default()
            },
        );
        assert!(plain.search("night", 5).is_empty());
    }
}
