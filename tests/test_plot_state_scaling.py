"""scripts/plot_state_scaling.py reads lateral_accuracy.py's paired output."""
import pytest


TEXT = """model0 = a.onnx
== data/heldout
   model0_oracle:  85.9 % of 576 lateral points; rows true, cols predicted [...]
      model0_own:  86.1 % of 576 lateral points; rows true, cols predicted [...]
      model1_own:  88.5 % of 576 lateral points; rows true, cols predicted [...]
model1_own - model0_own: +2.4 points, 95 % interval over 24 resampled configurations [+0.5, +4.3]
"""


def test_parse_takes_one_edge_sets_rows_and_intervals(tmp_path, load_script):
    ps = load_script("scripts/plot_state_scaling.py")
    acc, ci, n = ps.parse(TEXT, "own")
    assert (acc, ci, n) == ({"model0": 86.1, "model1": 88.5}, {"model1": (0.5, 4.3)}, 576)
    (tmp_path / "s.txt").write_text(TEXT)
    ps.main([str(tmp_path / "s.txt"), "--configurations", "40", "120", "--out", str(tmp_path / "p.png")])
    assert (tmp_path / "p.png").stat().st_size > 0
    with pytest.raises(SystemExit):     # three configuration counts for two models
        ps.main([str(tmp_path / "s.txt"), "--configurations", "40", "120", "160", "--out", str(tmp_path / "q.png")])
    (tmp_path / "n.txt").write_text(TEXT.rsplit("model1_own -", 1)[0])   # scored with --bootstrap 0: no interval
    with pytest.raises(SystemExit):
        ps.main([str(tmp_path / "n.txt"), "--configurations", "40", "120", "--out", str(tmp_path / "r.png")])
