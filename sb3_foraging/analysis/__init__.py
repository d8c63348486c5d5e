"""Analysis of populations: evaluation, pair metrics, language metrics, decoding, plots.

Pure functions over NumPy arrays and lists (no torch import): success-rate summaries and outcome
shares (:mod:`.metrics`), language metrics (:mod:`.language`), training diagnostics
(:mod:`.diagnostics`: speaker information; listener sensitivity, which runs the policy), linear
decoding (:mod:`.decoding`), t-SNE (:mod:`.embedding`), social-network distances (:mod:`.social`)
and PNG plots (:mod:`.plots`). Batched pair evaluation of agents, during training
(:func:`~.evaluation.evaluate_population`) and after it (:mod:`.evaluation`, :mod:`.report`),
lives in the modules named. scikit-learn is imported only when decoding or t-SNE runs.
"""

from sb3_foraging.analysis.decoding import (
    DecodingResult,
    decode_attribute,
    embedding_features,
    score_bins,
    token_features,
)
from sb3_foraging.analysis.embedding import effective_perplexity, tsne_embed
from sb3_foraging.analysis.language import (
    PAD,
    batch_edit_distance,
    bosdis,
    edit_distance,
    entropy,
    language_similarity,
    ls_matrix,
    mutual_information,
    normalised_edit_distance,
    pad_sequences,
    pairwise_edit_distance,
    population_ls,
    posdis,
    symbol_histogram,
    topsim,
)
from sb3_foraging.analysis.metrics import (
    OUTCOMES,
    cross_sr,
    episode_stats,
    ic,
    outcome_shares,
    outcome_shares_of_counts,
    self_sr,
    sr_matrix_from_episodes,
    sr_summary,
)
from sb3_foraging.analysis.social import (
    UNREACHABLE,
    by_distance,
    by_distance_stats,
    shortest_path_lengths,
)

__all__ = [
    "OUTCOMES",
    "PAD",
    "UNREACHABLE",
    "DecodingResult",
    "batch_edit_distance",
    "bosdis",
    "by_distance",
    "by_distance_stats",
    "cross_sr",
    "decode_attribute",
    "edit_distance",
    "effective_perplexity",
    "embedding_features",
    "entropy",
    "episode_stats",
    "ic",
    "language_similarity",
    "ls_matrix",
    "mutual_information",
    "normalised_edit_distance",
    "outcome_shares",
    "outcome_shares_of_counts",
    "pad_sequences",
    "pairwise_edit_distance",
    "population_ls",
    "posdis",
    "score_bins",
    "self_sr",
    "shortest_path_lengths",
    "sr_matrix_from_episodes",
    "sr_summary",
    "symbol_histogram",
    "token_features",
    "topsim",
    "tsne_embed",
]
