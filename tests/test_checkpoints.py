import numpy as np
import pytest
import torch

from rposelib.checkpoints import FORMAT, load_checkpoint, save_checkpoint
from rposelib.errors import CheckpointError


def test_round_trip(tmp_path):
    net = torch.nn.Linear(3, 2)
    p = save_checkpoint(
        tmp_path / "sub" / "m.pt",
        "lin",
        {"width": 3, "dims": (3, 2)},
        net.state_dict(),
        stats={"mean": np.zeros(3, np.float32), "n": np.int64(5)},
        trained_on={"seed": 1, "path": tmp_path},
        kind="test",
    )
    ck = load_checkpoint(p, kind="test", model="lin")
    assert ck["format"] == FORMAT and ck["config"]["dims"] == [3, 2]
    assert isinstance(ck["stats"]["mean"], torch.Tensor) and ck["stats"]["n"] == 5
    net2 = torch.nn.Linear(3, 2)
    net2.load_state_dict(ck["state_dict"])
    assert torch.equal(net2.weight, net.weight)
    assert not list((tmp_path / "sub").glob("*.tmp"))


def test_rejects_wrong_files(tmp_path):
    with pytest.raises(CheckpointError, match="does not exist"):
        load_checkpoint(tmp_path / "none.pt")
    torch.save({"format": "other"}, tmp_path / "o.pt")
    with pytest.raises(CheckpointError, match="expected 'rposelib-checkpoint-v1'"):
        load_checkpoint(tmp_path / "o.pt")
    (tmp_path / "g.pt").write_bytes(b"garbage")
    with pytest.raises(CheckpointError, match="not a readable"):
        load_checkpoint(tmp_path / "g.pt")
    p = save_checkpoint(tmp_path / "m.pt", "lin", {}, {}, kind="pose2d")
    with pytest.raises(CheckpointError, match="expected 'regressor'"):
        load_checkpoint(p, kind="regressor")
    with pytest.raises(CheckpointError, match="expected one of"):
        load_checkpoint(p, model=("mpm", "rpm"))


def test_refuses_unloadable_content(tmp_path):
    with pytest.raises(CheckpointError, match=r"config\['f'\]"):
        save_checkpoint(tmp_path / "m.pt", "x", {"f": object()}, {})
    assert not (tmp_path / "m.pt").exists()


def test_stale_temporaries_of_a_killed_save_are_removed_on_the_next_save(tmp_path):
    import os
    import time

    import torch

    from rposelib.checkpoints import STALE_TMP_S, save_checkpoint

    out = tmp_path / "m.pt"
    old = tmp_path / ".m.pt.abc123.tmp"  # what a SIGKILL mid-write leaves
    young = tmp_path / ".m.pt.def456.tmp"  # perhaps another process writing now
    for p in (old, young):
        p.write_bytes(b"partial")
    past = time.time() - STALE_TMP_S - 5
    os.utime(old, (past, past))
    save_checkpoint(out, "tiny", {}, {"w": torch.zeros(2)})
    assert out.is_file() and not old.exists() and young.exists()
