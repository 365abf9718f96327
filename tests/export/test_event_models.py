"""The event pipeline's networks ("Depth Estimation in Sparse Path Networks"): shapes, the LSTM's step against its
sequence, and export with the recurrent state the runtime carries."""

import numpy as np
import pytest
import torch

from export.contracts import depth_contract, path_contract, provenance
from export.event_models import EventDepthConfig, EventDepthNet, PathConfig, PathNet
from export.onnx_export import export_checked
from profiles import load_profile
from runtime.infer import ModelRunner
from runtime.preprocess import preprocessor_for

from ..event_profile import write_event_profile

UNTRAINED = provenance(trained=False, seed=0, epochs=0)


def test_depth_is_one_map_the_size_of_the_input_between_0_and_1():
    torch.manual_seed(0)
    net = EventDepthNet(EventDepthConfig()).eval()
    with torch.no_grad():
        depth = net(torch.randn(3, 5, 48, 64))
    assert depth.shape == (3, 1, 48, 64) and ((depth > 0) & (depth < 1)).all()


def test_a_sequence_is_the_same_as_its_steps_from_a_zero_state():
    torch.manual_seed(0)
    net = PathNet(PathConfig()).eval()
    depths = torch.rand(2, 5, 1, 48, 64)
    with torch.no_grad():
        sequence = net.sequence(depths)
        hidden = cell = torch.zeros(2, 128)
        for t in range(5):
            logits, hidden, cell = net(depths[:, t], hidden, cell)
            torch.testing.assert_close(logits, sequence[:, t])
    assert sequence.shape == (2, 5, 3)


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    folder = tmp_path_factory.mktemp("event")
    torch.manual_seed(0)
    depth_net, path_net = EventDepthNet(EventDepthConfig()), PathNet(PathConfig())
    _, depth_parity = export_checked(depth_net, (5, 48, 64), depth_contract(EventDepthConfig(), UNTRAINED),
                                     folder / "depth.onnx")  # fmt: skip
    _, path_parity = export_checked(path_net, (1, 48, 64), path_contract(PathConfig(), UNTRAINED), folder / "path.onnx")
    return folder, depth_parity, path_parity


def test_both_export_with_parity_and_the_state_is_an_output(exported):
    _, depth_parity, path_parity = exported
    assert depth_parity.ok and depth_parity.argmax_agreement is None  # a tensor has no classes
    assert path_parity.ok and path_parity.argmax_agreement == 1.0


def test_the_runtime_runs_the_pair_carries_the_lstm_state_and_resets_it(exported, tmp_path):
    folder, _, _ = exported
    profile = load_profile(str(write_event_profile(tmp_path, (folder / "depth.onnx", folder / "path.onnx"))))
    depth = ModelRunner(folder / "depth.onnx", profile, takes_frames=True, gives_logits=False)
    path = ModelRunner(folder / "path.onnx", profile, takes_frames=False, gives_logits=True)
    grid = np.random.default_rng(0).normal(size=(5, 96, 128)).astype(np.float32)
    tensor = preprocessor_for(profile.preprocess)(grid)
    first = path.run(depth.run(tensor)).copy()
    second = path.run(depth.run(tensor)).copy()
    assert first.shape == (1, 3) and np.isfinite(first).all()
    assert not np.allclose(first, second)  # the same frame, another state
    path.reset_state()
    np.testing.assert_allclose(path.run(depth.run(tensor)), first, rtol=1e-5, atol=1e-6)
