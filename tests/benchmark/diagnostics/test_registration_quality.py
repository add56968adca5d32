import numpy as np
from tsmrpm_bench.diagnostics.registration_quality import ends_and_order, measure, summarize
from tsmrpm_bench.grid import PAPER_GRID


def test_ends_and_order_reads_flips_and_folds():
    identity = np.eye(21)
    flipped = identity[::-1]
    folded = identity[[0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 12, 14, 16, 10, 11, 13, 15, 17, 18, 19, 20]]

    assert ends_and_order(identity) == (True, True)
    assert ends_and_order(flipped) == (False, True)  # reversed, but in order
    assert ends_and_order(folded) == (True, False)


def test_measure_registers_a_grid_subset_the_right_way_round_on_any_number_of_workers():
    every = len(PAPER_GRID) // 6 + 1

    serial = measure(PAPER_GRID, ["default"], every=every, workers=1)
    parallel = measure(PAPER_GRID, ["default"], every=every, workers=2)

    assert list(serial["trial_id"]) == list(range(0, len(PAPER_GRID), every))
    assert serial["good"].all()
    assert serial.drop(columns="registration_s").equals(parallel.drop(columns="registration_s"))
    summary = summarize(serial)
    assert summary.loc["default", "good"] == 1.0


def test_the_cpd_variant_reads_cpds_correspondence_the_same_way():
    every = len(PAPER_GRID) // 6 + 1

    rows = measure(PAPER_GRID, ["cpd", "default"], every=every, workers=1)

    cpd = rows[rows["variant"] == "cpd"]
    assert list(cpd["trial_id"]) == list(range(0, len(PAPER_GRID), every))
    assert cpd["objective"].isna().all()  # CPD minimises no Eq. (1)
    assert cpd["good"].equals(cpd["ends_right"] & cpd["no_fold"])
    assert set(summarize(rows).index) == {"cpd", "default"}


def test_registration_onto_what_a_camera_observes_counts_cloud_points_as_their_nodes():
    from tsmrpm_bench import configs
    from tsmrpm_bench.config import load_config
    from tsmrpm_bench.diagnostics.registration_quality import measure_observed

    config = load_config(configs.resolve("camera"))
    nodes_trial, overhead_trial = 517, 7350 + 517  # the first two settings of the sweep
    rows = measure_observed(config, [nodes_trial, overhead_trial])

    assert rows["target"].tolist() == [
        "onto the observation",
        "onto the observation",
        "onto the traced rope",
    ]
    assert rows["points"].tolist()[0] == 21 and rows["points"].tolist()[1] > 100
    assert rows["good"].all()  # a grid L from overhead: ends right, no fold
