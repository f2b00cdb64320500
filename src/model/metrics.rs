//! Binary classification metrics for a rare positive class: with 1.6% positives, accuracy says
//! little, so the balanced accuracy, precision, recall, F1 and ROC AUC come with it.

use serde::{Deserialize, Serialize};

#[derive(Clone, Copy, Debug, Default, PartialEq, Deserialize, Serialize)]
pub struct Metrics {
    pub loss: f64,
    pub accuracy: f64,
    /// Mean of the true positive and true negative rates.
    pub balanced_accuracy: f64,
    pub precision: f64,
    pub recall: f64,
    pub f1: f64,
    /// Area under the ROC curve; `None` when only one class is present.
    pub roc_auc: Option<f64>,
    /// The highest balanced accuracy of any threshold on the quality, and that threshold (a
    /// datapoint is called positive when its quality is at least it): what the ranking is worth
    /// once the operating point is chosen, whatever the class prior the network learned.
    #[serde(default)]
    pub best_balanced_accuracy: f64,
    #[serde(default)]
    pub best_threshold: f64,
    pub positives: usize,
    pub count: usize,
}

/// Metrics of qualities `scores` (positive when > 0.5) against `labels`; `loss` is passed
/// through. Precision of a model that predicts no positive is 0, as are undefined rates.
pub fn classification(scores: &[f32], labels: &[bool], loss: f64) -> Metrics {
    assert_eq!(scores.len(), labels.len());
    let (mut tp, mut fp, mut tn, mut fn_) = (0usize, 0usize, 0usize, 0usize);
    for (&s, &l) in scores.iter().zip(labels) {
        match (s > 0.5, l) {
            (true, true) => tp += 1,
            (true, false) => fp += 1,
            (false, false) => tn += 1,
            (false, true) => fn_ += 1,
        }
    }
    let ratio = |a: usize, b: usize| if b == 0 { 0.0 } else { a as f64 / b as f64 };
    let precision = ratio(tp, tp + fp);
    let recall = ratio(tp, tp + fn_);
    let specificity = ratio(tn, tn + fp);
    let best = best_threshold(scores, labels);
    Metrics {
        loss,
        accuracy: ratio(tp + tn, scores.len()),
        balanced_accuracy: (recall + specificity) / 2.0,
        precision,
        recall,
        f1: if precision + recall == 0.0 {
            0.0
        } else {
            2.0 * precision * recall / (precision + recall)
        },
        roc_auc: roc_auc(scores, labels),
        best_balanced_accuracy: best.0,
        best_threshold: best.1,
        positives: tp + fn_,
        count: scores.len(),
    }
}

/// `(balanced accuracy, threshold)` of the threshold that maximises the balanced accuracy of
/// "positive when the score is at least the threshold"; with one class only, (0.5, 0.5).
pub fn best_threshold(scores: &[f32], labels: &[bool]) -> (f64, f64) {
    let positives = labels.iter().filter(|&&l| l).count();
    let negatives = labels.len() - positives;
    if positives == 0 || negatives == 0 {
        return (0.5, 0.5);
    }
    let mut order: Vec<usize> = (0..scores.len()).collect();
    // Highest score first: lowering the threshold past a group of tied scores calls them all
    // positive at once.
    order.sort_by(|&a, &b| scores[b].total_cmp(&scores[a]));
    let (mut tp, mut fp) = (0usize, 0usize);
    // Calling nothing positive: balanced accuracy 1/2.
    let mut best = (0.5, f64::from(scores[order[0]]) + 1.0);
    let mut i = 0;
    while i < order.len() {
        let threshold = scores[order[i]];
        while i < order.len() && scores[order[i]] == threshold {
            if labels[order[i]] {
                tp += 1;
            } else {
                fp += 1;
            }
            i += 1;
        }
        let tpr = tp as f64 / positives as f64;
        let tnr = 1.0 - fp as f64 / negatives as f64;
        let balanced = (tpr + tnr) / 2.0;
        if balanced > best.0 {
            best = (balanced, f64::from(threshold));
        }
    }
    best
}

/// The probability that a random positive scores above a random negative, ties counting half
/// (the Mann-Whitney U statistic over the product of the class sizes).
pub fn roc_auc(scores: &[f32], labels: &[bool]) -> Option<f64> {
    let positives = labels.iter().filter(|&&l| l).count();
    let negatives = labels.len() - positives;
    if positives == 0 || negatives == 0 {
        return None;
    }
    let mut order: Vec<usize> = (0..scores.len()).collect();
    order.sort_by(|&a, &b| scores[a].total_cmp(&scores[b]));
    // Ranks from 1, tied scores sharing their average rank.
    let mut positive_rank_sum = 0.0;
    let mut i = 0;
    while i < order.len() {
        let mut j = i;
        while j + 1 < order.len() && scores[order[j + 1]] == scores[order[i]] {
            j += 1;
        }
        let rank = (i + j) as f64 / 2.0 + 1.0;
        positive_rank_sum += rank * order[i..=j].iter().filter(|&&k| labels[k]).count() as f64;
        i = j + 1;
    }
    let u = positive_rank_sum - (positives * (positives + 1)) as f64 / 2.0;
    Some(u / (positives * negatives) as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn confusion_rates_by_hand() {
        // tp 2, fn 1, fp 1, tn 4.
        let scores = [0.9, 0.8, 0.2, 0.7, 0.1, 0.1, 0.3, 0.4];
        let labels = [true, true, true, false, false, false, false, false];
        let m = classification(&scores, &labels, 0.5);
        assert_eq!(m.accuracy, 6.0 / 8.0);
        assert_eq!(m.precision, 2.0 / 3.0);
        assert_eq!(m.recall, 2.0 / 3.0);
        assert!((m.f1 - 2.0 / 3.0).abs() < 1e-12);
        assert!((m.balanced_accuracy - (2.0 / 3.0 + 4.0 / 5.0) / 2.0).abs() < 1e-12);
        assert_eq!((m.positives, m.count, m.loss), (3, 8, 0.5));
    }

    #[test]
    fn auc_counts_ordered_pairs_and_half_ties() {
        let labels = [true, false, true, false];
        assert_eq!(roc_auc(&[0.9, 0.1, 0.8, 0.2], &labels), Some(1.0));
        assert_eq!(roc_auc(&[0.1, 0.9, 0.2, 0.8], &labels), Some(0.0));
        // Pairs (p, n): (0.5, 0.5) tie, (0.5, 0.1) win, (0.3, 0.5) loss, (0.3, 0.1) win.
        assert_eq!(roc_auc(&[0.5, 0.5, 0.3, 0.1], &labels), Some(2.5 / 4.0));
        assert_eq!(roc_auc(&[0.5, 0.5], &[false, false]), None);
    }

    #[test]
    fn the_best_threshold_separates_what_it_can() {
        let labels = [true, false, true, false, false];
        // Perfectly ranked, however small the scores: the threshold is the lowest positive's.
        let (b, t) = best_threshold(&[0.03, 0.01, 0.02, 0.0, 0.01], &labels);
        assert_eq!(b, 1.0);
        assert_eq!(t, f64::from(0.02f32));
        // One positive ranked below a negative: 0.9 calls 1 of 2 positives and no negative,
        // (1/2 + 1) / 2; 0.4 calls both positives and 1 of 3 negatives, (1 + 2/3) / 2, better.
        let (b, t) = best_threshold(&[0.9, 0.5, 0.4, 0.1, 0.2], &labels);
        assert!((b - 5.0 / 6.0).abs() < 1e-12, "{b}");
        assert_eq!(t, f64::from(0.4f32));
        assert_eq!(best_threshold(&[0.3, 0.2], &[true, true]), (0.5, 0.5));
    }

    #[test]
    fn a_model_that_says_no_to_everything_has_balanced_accuracy_one_half() {
        let labels: Vec<bool> = (0..100).map(|i| i < 2).collect();
        let m = classification(&[0.0; 100], &labels, 0.0);
        assert_eq!(m.accuracy, 0.98);
        assert_eq!(
            (m.balanced_accuracy, m.precision, m.recall, m.f1),
            (0.5, 0.0, 0.0, 0.0)
        );
    }
}
