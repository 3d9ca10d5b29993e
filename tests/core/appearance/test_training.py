import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from vtslam_cli.core.appearance.training import (
    Role,
    SequenceRef,
    TrainConfig,
    check_split,
    class_index,
    class_metrics,
    confusion_matrix,
)
from vtslam_cli.errors import ConfigError, InputError, ShapeError


def ref(name: str, role: Role, fingerprint: str | None = None) -> SequenceRef:
    return SequenceRef(name, fingerprint or f"fp-{name}", role)


class TestTrainConfig:
    def test_thesis_defaults(self) -> None:
        conf = TrainConfig()
        assert (conf.lr_head, conf.lr_backbone, conf.lr_step_epochs, conf.lr_gamma) == (1e-3, 1e-5, 15, 0.2)
        assert (conf.batch_size, conf.epochs, conf.descriptor_dim, conf.dropout) == (128, 60, 1024, 0.5)

    @pytest.mark.parametrize("recon_size", [(20, 32), (24, 4), (0, 8)])
    def test_recon_size_multiple_of_8(self, recon_size: tuple[int, int]) -> None:
        with pytest.raises(ConfigError, match="recon_size"):
            TrainConfig(recon_size=recon_size)

    @pytest.mark.parametrize(("key", "value"), [("epochs", 0), ("batch_size", 0), ("lr_head", 0.0),
                                                ("dropout", 1.0), ("recon_weight", -1.0)])
    def test_out_of_range(self, key: str, value: float) -> None:
        with pytest.raises(ConfigError, match=key):
            TrainConfig(**{key: value})

    def test_val_and_test_names_disjoint(self) -> None:
        with pytest.raises(ConfigError, match="seq2"):
            TrainConfig(val_sequences=("seq2",), test_sequences=("seq2", "seq3"))


class TestCheckSplit:
    def test_groups_in_order(self) -> None:
        refs = [ref("a", Role.TRAIN), ref("b", Role.TRAIN), ref("c", Role.VAL), ref("d", Role.TEST)]
        groups = check_split(refs)
        assert [r.name for r in groups[Role.TRAIN]] == ["a", "b"]
        assert [r.name for r in groups[Role.VAL]] == ["c"] and [r.name for r in groups[Role.TEST]] == ["d"]

    def test_same_name_in_two_sets_is_a_leak(self) -> None:
        refs = [ref("a", Role.TRAIN), ref("b", Role.VAL), ref("a", Role.TEST, "other-content")]
        with pytest.raises(InputError, match="'a' would be in both the train and the test set"):
            check_split(refs)

    def test_same_content_under_two_names_is_a_leak(self) -> None:
        refs = [ref("a", Role.TRAIN, "x"), ref("copy-of-a", Role.VAL, "x"), ref("c", Role.TEST)]
        with pytest.raises(InputError, match="same content"):
            check_split(refs)

    def test_twice_in_one_set(self) -> None:
        with pytest.raises(InputError, match="given twice to the train set"):
            check_split([ref("a", Role.TRAIN), ref("a", Role.TRAIN), ref("b", Role.VAL), ref("c", Role.TEST)])

    @pytest.mark.parametrize("missing", list(Role))
    def test_every_set_needs_a_sequence(self, missing: Role) -> None:
        refs = [ref(role.value, role) for role in Role if role is not missing]
        with pytest.raises(InputError, match=f"no {missing.value} sequence"):
            check_split(refs)

    @given(st.lists(st.sampled_from(list(Role)), min_size=3, max_size=12))
    def test_disjoint_names_never_refused_when_each_set_filled(self, roles: list[Role]) -> None:
        refs = [ref(f"s{i}", role) for i, role in enumerate(roles)]
        if set(roles) != set(Role):
            with pytest.raises(InputError):
                check_split(refs)
            return
        groups = check_split(refs)
        assert sum(len(g) for g in groups.values()) == len(refs)
        names = [{r.name for r in g} for g in groups.values()]
        assert not (names[0] & names[1]) and not (names[0] & names[2]) and not (names[1] & names[2])


class TestConfusion:
    @given(st.integers(2, 6).flatmap(lambda c: st.tuples(
        st.just(c), st.lists(st.tuples(st.integers(0, c - 1), st.integers(0, c - 1)), max_size=60))))
    def test_counts(self, case: tuple[int, list[tuple[int, int]]]) -> None:
        n_classes, pairs = case
        true = np.array([t for t, _ in pairs], dtype=np.int64)
        predicted = np.array([p for _, p in pairs], dtype=np.int64)
        matrix = confusion_matrix(true, predicted, n_classes)
        assert matrix.sum() == len(pairs)
        assert np.array_equal(matrix.sum(axis=1), np.bincount(true, minlength=n_classes))
        assert np.array_equal(matrix.sum(axis=0), np.bincount(predicted, minlength=n_classes))
        assert np.trace(matrix) == int((true == predicted).sum())

    def test_does_not_mutate(self) -> None:
        true = np.array([0, 1, 1])
        predicted = np.array([0, 0, 1])
        confusion_matrix(true, predicted, 2)
        assert true.tolist() == [0, 1, 1] and predicted.tolist() == [0, 0, 1]

    def test_bad_inputs(self) -> None:
        with pytest.raises(ShapeError, match=r"\(3,\) and \(2,\)"):
            confusion_matrix(np.zeros(3, int), np.zeros(2, int), 2)
        with pytest.raises(ShapeError, match="outside"):
            confusion_matrix(np.array([0, 2]), np.array([0, 1]), 2)

    def test_metrics(self) -> None:
        matrix = np.array([[3, 1, 0], [0, 2, 0], [0, 0, 0]])
        metrics = class_metrics(matrix, ["A", "B", "C"])
        assert metrics.accuracy == pytest.approx(5 / 6)
        assert metrics.recall["A"] == pytest.approx(0.75) and metrics.recall["B"] == 1.0
        assert np.isnan(metrics.recall["C"]) and np.isnan(metrics.precision["C"])
        assert metrics.balanced_accuracy == pytest.approx(0.875)
        assert metrics.support == {"A": 4, "B": 2, "C": 0}

    def test_metrics_shape(self) -> None:
        with pytest.raises(ShapeError):
            class_metrics(np.zeros((2, 2)), ["A", "B", "C"])

    def test_class_index_marks_unknown(self) -> None:
        assert class_index(["KT", "CR", "ST"], {"CR": 0, "KT": 1}).tolist() == [1, 0, -1]
