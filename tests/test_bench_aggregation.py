"""``finken bench aggregation``: per-seed swarm statistics, measured not assumed."""

from finken.bench.aggregation import run_seed


def test_a_seed_reports_aggregation_collisions_and_neighbour_distances():
    row = run_seed(3, duration=12.0)
    assert row["seed"] == 3
    assert 0.0 <= row["aggregated_share"] <= 1.0
    assert row["aggregated_ever"] == (row["aggregated_first_s"] is not None)
    # four finkens, 2 s after settling at 10 s: 40 (or 41, by rounding of t) steps × 4 distances
    assert len(row["nn_distances"]) in (4 * 40, 4 * 41)
    assert min(row["nn_distances"]) > 0.26  # no two collision spheres overlap
