"""posebench6d.evaluate and posebench6d.Scorer on MegaPose's LM-O estimates: the official ARs."""

import numpy as np
import posebench6d
import pytest
from conftest import GROUND_TRUTH, MEGAPOSE, read_results

AR_MSSD = 0.49411764705882344
AR_MSPD = 0.6067128027681661


def test_evaluate_gives_the_official_scores_and_the_arrays(shared):
    result = posebench6d.evaluate(shared / "lmo", shared / MEGAPOSE)
    assert result["protocol"] == "bop"
    assert result["bop19"]["ar_mssd"] == AR_MSSD
    assert result["bop19"]["ar_mspd"] == AR_MSPD
    assert result["ad"]["overall"] == 643 / 1445
    targets = result["target_values"]
    assert len(targets["ad"]) == result["targets"] == 1445
    assert targets["ad"].sum() == 643
    assert np.mean(targets["ar_mssd"]) == pytest.approx(AR_MSSD, abs=1e-15)
    pairs = result["pair_errors"]
    assert len(pairs["ad_mm"]) == 1205
    assert set(np.unique(pairs["scene_id"])) == {2}


def test_the_scorer_scores_arrays_like_the_file_and_ground_truth_at_one(shared):
    scorer = posebench6d.Scorer(shared / "lmo")
    assert scorer.target_count == 1445
    arrays = read_results(shared / MEGAPOSE)
    first = scorer.score(*arrays)
    assert first["bop19"]["ar_mssd"] == AR_MSSD
    assert first["bop19"]["ar_mspd"] == AR_MSPD
    assert first["ad"]["overall"] == 643 / 1445
    # Built once, it scores again: the same numbers, and ground truth scores 1.
    again = scorer.score(*arrays)
    assert np.array_equal(again["pair_errors"]["ad_mm"], first["pair_errors"]["ad_mm"])
    truth = scorer.score(*read_results(shared / GROUND_TRUTH))
    assert truth["bop19"]["ar_mssd"] == 1.0 and truth["bop19"]["ar_mspd"] == 1.0
    assert truth["ad"]["overall"] == 1.0


def test_bad_input_raises_posebenchs_one_line_messages(shared, tmp_path):
    scorer = posebench6d.Scorer(shared / "lmo")
    scene_id, im_id, obj_id, score, R, t = read_results(shared / GROUND_TRUTH)
    with pytest.raises(posebench6d.PosebenchError, match="score has 3 values but R has 1445 poses"):
        scorer.score(scene_id, im_id, obj_id, score[:3], R, t)
    R = R.copy()
    R[5, 0, 0] = np.nan
    with pytest.raises(posebench6d.PosebenchError, match="pose 5 of R_est, t_est has a NaN or infinite value"):
        scorer.score(scene_id, im_id, obj_id, score, R, t)
    with pytest.raises(posebench6d.PosebenchError, match="cannot read .*no-such-dataset: no such dataset folder"):
        posebench6d.Scorer(tmp_path / "no-such-dataset")
    bad = tmp_path / "bad.csv"
    bad.write_text("scene_id,im_id,obj_id,score,R,t,time\n2,3,1,0.5,1 0 0,0 0 1,-1\n")
    with pytest.raises(posebench6d.PosebenchError, match="bad.csv") as e:
        posebench6d.evaluate(shared / "lmo", bad)
    assert "\n" not in str(e.value)
    with pytest.raises(
        posebench6d.PosebenchError, match="protocol 'bogus' is unknown: the protocols are bop, densefusion"
    ):
        posebench6d.evaluate(shared / "lmo", shared / MEGAPOSE, protocol="bogus")


def test_evaluate_scores_the_detection_task_as_the_toolkit(shared):
    result = posebench6d.evaluate(shared / "lmo", shared / MEGAPOSE, task="detection")
    detection = result["detection"]
    # The toolkit's own test values (eval_bop24_pose_test.py).
    assert detection["bop24_mAP"] == pytest.approx(0.5042672464610656, abs=1e-12)
    assert detection["bop24_mAP_mssd"] == pytest.approx(0.44000810549674874, abs=1e-12)
    assert detection["bop24_mAP_mspd"] == pytest.approx(0.5685263874253823, abs=1e-12)
    assert detection["bop25_mAP_mm"] == pytest.approx(0.10325256804363071, abs=1e-12)
    assert result["task"] == "detection"
    pairs = result["pair_errors"]
    assert len(pairs["mssd_mm"]) == result["evaluated"] > 0
    assert result["target_values"] == {}
    with pytest.raises(posebench6d.PosebenchError, match="the tasks are localization, detection"):
        posebench6d.evaluate(shared / "lmo", shared / MEGAPOSE, task="detect")
