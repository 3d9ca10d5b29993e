"""Semantic places: objects per node, a sentence per node, and natural-language queries scored against them.

A node's frames (its keyframes, or every few frames of its segments: :class:`FrameSource`) are run
through a detector; the detections are aggregated per node (how often each class was seen, its best
confidence, in how many of those frames). A *vocabulary* — room types, the objects
they hold and their names, all data from the config — turns a node's objects into a distribution over
room types. A query reaches the map through a multilingual sentence embedding only:

1. the query is compared with the phrase of every *concept* (each room type and each COCO class,
   ``"the kitchen"``, ``"a refrigerator"``) and with *background* phrases (places an indoor map does not
   hold and generic references such as ``"a place"``); a softmax at ``temperature`` over these cosines
   gives the probability ``p(c | query)`` of each concept, and the background absorbs what the map's
   vocabulary cannot explain;
2. a node's *presence* of each concept is its room-type affinity (room concepts: the mean over its
   frames of each frame's affinity, 1 for the room type a frame fits best, with ``room_prior_share`` of
   a typical node's frames added as empty frames so that a room seen in a few frames counts less, see
   :func:`~vtslam_cli.core.semantics.presence.frame_room_affinity`) or the detector's best confidence
   scaled by the share of its frames that saw the object (object concepts, full from ``object_share`` of
   the frames on), in [0, 1]; where the detections come with boxes, a detection weighs by how large it
   shows against the map's closest views of its class
   (:func:`~vtslam_cli.core.semantics.presence.prominence_weights`), so an object seen through a doorway
   from the next room counts less there;
3. the score of a node is ``sum_c p(c | query) * presence(node, c)`` — the probability that what the
   query asks for is at that node. The best score is also the rejection statistic: below
   ``min_score`` no place in the map matches. The threshold is fitted from labelled queries
   (:func:`fit_threshold`, Youden's J) and measured by ``vtslam evaluate query``.

The thesis's method (cosine between the query and the node sentence) is kept as
:attr:`QueryMethod.SENTENCE` for comparison.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from vtslam_cli.core.semantics.config import COCO_CLASSES, LanguageVocabulary, ObjectNames, QueryMethod, RoomType
from vtslam_cli.errors import ShapeError

__all__ = [
    "QueryScores",
    "Vocabulary",
    "build_vocabulary",
    "describe",
    "rank_nodes",
    "score_queries",
]


def _article(word: str) -> str:
    return "an" if word[:1].lower() in "aeiou" else "a"


def describe(objects: Sequence[str], room_type: str | None = None, max_objects: int = 6) -> str:
    """The node sentence: ``"a kitchen with a refrigerator, a microwave and a sink"``.

    Objects keep their given (deterministic) order; at most ``max_objects`` are listed.
    """
    head = f"{_article(room_type)} {room_type}" if room_type else "a place"
    listed = [f"{_article(o)} {o}" for o in list(objects)[:max_objects]]
    if not listed:
        return head if room_type else "a place where nothing was recognised"
    if len(listed) == 1:
        return f"{head} with {listed[0]}"
    return f"{head} with {', '.join(listed[:-1])} and {listed[-1]}"


@dataclasses.dataclass(frozen=True)
class Vocabulary:
    """The concepts a query can reach and the phrases that name them.

    Concepts are the room types then the COCO classes (``room:kitchen``, ``object:cup``); every
    concept has one or more phrases, stored contiguously (``phrase_concept`` is non-decreasing).
    """

    keys: tuple[str, ...]  # (C,)
    phrases: tuple[str, ...]  # (P,)
    phrase_concept: np.ndarray  # (P,) int64 index into keys, non-decreasing
    rooms: tuple[RoomType, ...]

    @property
    def num_rooms(self) -> int:
        return len(self.rooms)


def build_vocabulary(
    rooms: Sequence[RoomType], object_names: Sequence[ObjectNames] = (), classes: Sequence[str] = COCO_CLASSES,
    languages: Sequence[LanguageVocabulary] = (),
) -> Vocabulary:
    """Concepts and phrases: ``"the <room name>"`` for each name of each room, ``"a <object>"`` for each class.

    Each of ``languages`` adds its phrases of the rooms and classes it names, as written (names of rooms
    not in ``rooms`` are ignored: a building's configuration says which room types it has).
    """
    aliases: dict[str, list[str]] = {}
    for entry in object_names:
        aliases.setdefault(entry.object, []).extend(f"{_article(n)} {n}" for n in entry.names)
    room_phrases: dict[str, list[str]] = {}
    for language in languages:
        for name, written in language.rooms:
            room_phrases.setdefault(name, []).extend(written)
        for name, written in language.objects:
            aliases.setdefault(name, []).extend(written)
    keys: list[str] = []
    phrases: list[str] = []
    owner: list[int] = []
    for room in rooms:
        for phrase in (*(f"the {name}" for name in room.names), *room_phrases.get(room.name, [])):
            phrases.append(phrase)
            owner.append(len(keys))
        keys.append(f"room:{room.name}")
    for name in classes:
        for phrase in (f"{_article(name)} {name}", *aliases.get(name, [])):
            phrases.append(phrase)
            owner.append(len(keys))
        keys.append(f"object:{name}")
    return Vocabulary(tuple(keys), tuple(phrases), np.asarray(owner, dtype=np.int64), tuple(rooms))


@dataclasses.dataclass(frozen=True)
class QueryScores:
    """Scores of Q queries against K nodes, and what each query was understood to ask for."""

    scores: np.ndarray  # (Q, K) float64; concepts: probability in [0, 1]; sentence: cosine
    concept_probability: np.ndarray  # (Q, C) float64 p(concept | query); zeros for the sentence method
    background_probability: np.ndarray  # (Q,) float64 mass on background phrases
    sentence_similarity: np.ndarray  # (Q, K) float64 cosine query ↔ node sentence
    support: np.ndarray  # (Q, K) float64 the score with frequency-weighted presence (first tie-breaker)

    @property
    def best(self) -> np.ndarray:
        """(Q,) best node score of each query: the rejection statistic (−inf for an empty map)."""
        if self.scores.shape[1] == 0:
            return np.full(self.scores.shape[0], -np.inf)
        return self.scores.max(axis=1)


def _check_embeddings(name: str, emb: np.ndarray, dim: int | None) -> np.ndarray:
    emb = np.asarray(emb, dtype=np.float64)
    if emb.ndim != 2 or (dim is not None and emb.shape[1] != dim):
        want = f"(N, {dim})" if dim is not None else "(N, E)"
        raise ShapeError(f"{name} must be {want} embeddings, got shape {emb.shape}")
    return emb


def score_queries(
    query_emb: np.ndarray,
    phrase_emb: np.ndarray,
    vocabulary: Vocabulary,
    background_emb: np.ndarray,
    presence: np.ndarray,
    sentence_emb: np.ndarray,
    *,
    support: np.ndarray | None = None,
    method: QueryMethod = QueryMethod.CONCEPTS,
    temperature: float = 0.03,
) -> QueryScores:
    """Score queries (Q, E) against nodes; embeddings are L2-normalised rows of one encoder.

    ``phrase_emb`` (P, E) embeds ``vocabulary.phrases``, ``background_emb`` (B, E) the background
    phrases, ``presence`` (K, C) comes from :func:`~vtslam_cli.core.semantics.presence.node_presence` and
    ``sentence_emb`` (K, E) embeds the node sentences; ``support`` (K, C) is that function's
    ``by_frequency`` presence (default: presence).
    """
    q = _check_embeddings("query_emb", query_emb, None)
    dim = q.shape[1]
    phrases = _check_embeddings("phrase_emb", phrase_emb, dim)
    background = _check_embeddings("background_emb", background_emb, dim) if len(background_emb) else np.zeros((0, dim))
    sentences = _check_embeddings("sentence_emb", sentence_emb, dim) if len(sentence_emb) else np.zeros((0, dim))
    presence = np.asarray(presence, dtype=np.float64)
    c = len(vocabulary.keys)
    if len(phrases) != len(vocabulary.phrases):
        raise ShapeError(f"phrase_emb has {len(phrases)} rows, the vocabulary {len(vocabulary.phrases)} phrases")
    if presence.ndim != 2 or presence.shape[1] != c or presence.shape[0] != len(sentences):
        raise ShapeError(f"presence must be ({len(sentences)}, {c}), got {presence.shape}")
    support = presence if support is None else np.asarray(support, dtype=np.float64)
    if support.shape != presence.shape:
        raise ShapeError(f"support must be {presence.shape} like presence, got {support.shape}")
    if temperature <= 0:
        raise ShapeError(f"temperature must be positive, got {temperature}")
    sentence_sim = q @ sentences.T  # (Q, K)
    nq = len(q)
    if method is QueryMethod.SENTENCE:
        return QueryScores(sentence_sim, np.zeros((nq, c)), np.zeros(nq), sentence_sim, sentence_sim)
    phrase_sim = q @ phrases.T  # (Q, P)
    starts = np.flatnonzero(np.r_[True, np.diff(vocabulary.phrase_concept) != 0])
    concept_sim = np.maximum.reduceat(phrase_sim, starts, axis=1) if nq else np.zeros((0, c))  # (Q, C)
    logits = np.concatenate([concept_sim, q @ background.T], axis=1) / temperature
    logits -= logits.max(axis=1, keepdims=True) if nq else 0.0
    prob = np.exp(logits)
    prob /= prob.sum(axis=1, keepdims=True)
    concept_prob = prob[:, :c]
    return QueryScores(concept_prob @ presence.T, concept_prob, prob[:, c:].sum(axis=1), sentence_sim,
                       concept_prob @ support.T)


def rank_nodes(scores: np.ndarray, tiebreak: np.ndarray, node_id: np.ndarray, top_k: int | None = None,
               *, second: np.ndarray | None = None) -> np.ndarray:
    """Rows (k,) of the best nodes for one query.

    Order: score, then ``tiebreak`` (the support), then ``second`` (the sentence similarity), all
    descending, then node id. Scores are compared to 1e-9 so that float noise does not decide ties.
    """
    scores = np.round(np.asarray(scores, dtype=np.float64), 9)
    keys = [np.asarray(node_id), -np.round(np.asarray(tiebreak, dtype=np.float64), 9), -scores]
    if second is not None:
        keys.insert(1, -np.round(np.asarray(second, dtype=np.float64), 6))
    order = np.lexsort(tuple(keys))
    return order if top_k is None else order[:top_k]
