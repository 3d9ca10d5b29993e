"""The rotation-invariant panorama encoder ``efficientnet-lite0-pano`` and its parts."""

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from torch import nn

from vtslam_cli.core.simulation.office import generate_office
from vtslam_cli.core.simulation.render import Renderer
from vtslam_cli.core.simulation.scene import scene_from_office
from vtslam_cli.core.simulation.world import Camera, Condition, Projection
from vtslam_cli.models import encoders
from vtslam_cli.models.panorama import BandPool, CircularConv2d, band_pool_dim, circular_width


class _SamePadding(nn.Conv2d):
    """Stands in for efficientnet's ``Conv2dDynamicSamePadding`` (TensorFlow "same", zeros)."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        ih, iw = x.shape[-2:]
        kh, kw = self.weight.shape[-2:]
        sh, sw = self.stride
        pad_h = max((math.ceil(ih / sh) - 1) * sh + kh - ih, 0)
        pad_w = max((math.ceil(iw / sw) - 1) * sw + kw - iw, 0)
        x = nn.functional.pad(x, [pad_w // 2, pad_w - pad_w // 2, pad_h // 2, pad_h - pad_h // 2])
        return nn.functional.conv2d(x, self.weight, self.bias, self.stride, 0)


def _net() -> nn.Module:
    torch.manual_seed(0)
    return nn.Sequential(_SamePadding(3, 8, 3, stride=2), nn.ReLU(), nn.Conv2d(8, 8, 3, padding=1), nn.ReLU(),
                         _SamePadding(8, 4, 5, stride=2), nn.Conv2d(4, 4, 1)).eval()


class TestCircularConv:
    def test_every_padded_conv_wraps_and_pointwise_ones_stay(self) -> None:
        wrapped = circular_width(_net())
        kinds = [type(m).__name__ for m in wrapped]
        assert kinds == ["CircularConv2d", "ReLU", "CircularConv2d", "ReLU", "CircularConv2d", "Conv2d"]
        assert [m.tf_same for m in wrapped if isinstance(m, CircularConv2d)] == [True, False, True]

    @settings(max_examples=20, deadline=None)
    @given(st.integers(0, 7))
    def test_shift_by_the_stride_shifts_the_output(self, k: int) -> None:
        wrapped = circular_width(_net())
        x = torch.randn(1, 3, 12, 32, generator=torch.Generator().manual_seed(k))
        with torch.inference_mode():
            out = wrapped(x)
            shifted = wrapped(torch.roll(x, 4 * k, dims=3))  # the network's stride is 4
        torch.testing.assert_close(shifted, torch.roll(out, k, dims=3), atol=1e-5, rtol=1e-5)

    def test_matches_zero_padding_away_from_the_seam(self) -> None:
        net = _net()
        x = torch.randn(1, 3, 12, 32, generator=torch.Generator().manual_seed(1))
        with torch.inference_mode():
            zero, wrap = net(x), circular_width(net)(x)
        torch.testing.assert_close(zero[..., 2:-2], wrap[..., 2:-2])
        assert not torch.allclose(zero[..., 0], wrap[..., 0])


class TestBandPool:
    @settings(max_examples=30, deadline=None)
    @given(st.integers(0, 40), st.integers(0, 3))
    def test_any_circular_shift_of_the_columns_leaves_it_unchanged(self, k: int, harmonics: int) -> None:
        fmap = torch.randn(2, 6, 5, 16, generator=torch.Generator().manual_seed(k))
        pool = BandPool((1, 2, 3), harmonics)
        torch.testing.assert_close(pool(torch.roll(fmap, k, dims=3)), pool(fmap), atol=1e-5, rtol=1e-5)

    def test_cells_are_unit_and_the_mean_keeps_its_sign(self) -> None:
        fmap = torch.randn(1, 6, 4, 8, generator=torch.Generator().manual_seed(2))
        out = BandPool((1, 2), 1)(fmap)
        assert out.shape == (1, band_pool_dim(6, (1, 2), 1)) == (1, 36)
        cells = out.reshape(6, 6)  # (bands · (1 + harmonics), C)
        torch.testing.assert_close(cells.norm(dim=1), torch.ones(6))
        mean = fmap.mean(dim=(2, 3))[0]
        torch.testing.assert_close(cells[0], mean / mean.norm())
        assert not torch.allclose(BandPool((1,), 0)(-fmap), BandPool((1,), 0)(fmap))

    def test_fewer_columns_than_harmonics_pads(self) -> None:
        out = BandPool((1,), 3)(torch.rand(1, 4, 2, 2))
        assert out.shape == (1, band_pool_dim(4, (1,), 3)) and torch.isfinite(out).all()


@pytest.fixture(scope="module")
def panoramas() -> tuple[np.ndarray, np.ndarray]:
    """Two 512×160 panoramas (BGR) of a generated office: the corridor and a room off it."""
    office = generate_office(3, rooms_min=6, rooms_max=6, corridors_max=1)
    scene = scene_from_office(office, style_seed=3)
    renderer = Renderer(scene, Camera(512, 160, projection=Projection.PANORAMIC), Condition.CLOUDY, noise_scale=0.0)
    (x0, y0), (x1, y1) = office.corridors[0].centreline_m
    spots = [((x0 + x1) / 2, (y0 + y1) / 2), office.rooms[0].tour_m[0]]
    corridor, room = (np.ascontiguousarray(renderer.render((x, y, 0.4)).image[:, :, ::-1]) for x, y in spots)
    return corridor, room


@pytest.fixture(scope="module")
def pano_encoder() -> encoders.Encoder:
    return encoders.load_encoder(encoders.PANORAMA_ENCODER, short_side_px=160)


class TestPanoramaEncoder:
    def test_registered_with_its_identity_and_size(self, pano_encoder: encoders.ImageEncoder) -> None:
        assert encoders.PANORAMA_ENCODER in encoders.encoder_names()
        assert pano_encoder.dim == 2304
        assert pano_encoder.identity.startswith("efficientnet-lite0-pano@") and pano_encoder.identity.endswith(":160px")
        assert pano_encoder.identity == encoders.encoder_identity(encoders.PANORAMA_ENCODER, short_side_px=160)
        assert pano_encoder.size_for((160, 512)) == (160, 512)

    def test_turning_leaves_it_unchanged_other_rooms_do_not(self, pano_encoder: encoders.ImageEncoder,
                                                           panoramas: tuple[np.ndarray, np.ndarray]) -> None:
        corridor, room = panoramas
        by_stride = [np.roll(corridor, 32 * k, axis=1) for k in (1, 5, 11)]  # whole strides of the network
        between = [np.roll(corridor, k, axis=1) for k in (1, 7, 100, 333)]
        batch = np.stack([pano_encoder.preprocess(im) for im in (corridor, *by_stride, *between, room)])
        d = pano_encoder.forward(batch)
        cos = d @ d[0]
        assert cos[1:4].min() >= 0.999  # measured 1.0
        assert cos[4:8].min() >= 0.94  # measured 0.95–0.99: the network is not shift-equivariant between strides
        assert cos[8] < 0.85  # another room

    def test_default_encoder_unchanged(self) -> None:
        assert encoders.ENCODERS["efficientnet-lite0-spp"].levels == (1, 2, 3)
        assert encoders.PANORAMA_ENCODER not in encoders.ENCODERS

