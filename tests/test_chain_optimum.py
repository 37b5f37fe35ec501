"""The rendezvous optimum on an N-link cable: the two-link optimum at N = 2, mesh convergence, re-integration."""
import dataclasses

import numpy as np
import pytest

from baselines.chain_optimum import chain_mesh, check_mesh, refine_links, solve_chain_rendezvous
from baselines.optimum_cache import nominal_optimum
from towcable_env import model
from towcable_env.chain import chain_state_from_two_link, chain_tip_position


def test_refine_links_puts_each_new_link_on_the_old_link_under_its_middle():
    state = np.arange(14.0)  # four links: angles 2..5 (theta1 at 2), l 6, rates 9..12, reel 13
    eight = refine_links(state, 8)
    assert eight.shape == (22,)
    assert eight[:3].tolist() == [0.0, 1.0, 2.0] and eight[10:14].tolist() == [6.0, 7.0, 8.0, 9.0]
    # The lower 500 m in 3 links (angles 3, 4, 5), then in 7: their middles at 1/14, 3/14, ... 13/14 of it.
    assert eight[3:10].tolist() == [3.0, 3.0, 4.0, 4.0, 4.0, 5.0, 5.0]
    assert eight[14:21].tolist() == [10.0, 10.0, 11.0, 11.0, 11.0, 12.0, 12.0] and eight[21] == 13.0
    two = model.INITIAL_STATE + np.linspace(0.0, 0.9, 10)
    np.testing.assert_array_equal(refine_links(two, 5), chain_state_from_two_link(two, 5))
    with pytest.raises(ValueError, match="from 4 to 3"):
        refine_links(state, 3)


def test_meshes_are_checked_and_the_default_follows_the_link_count():
    fractions, counts = check_mesh(chain_mesh(4))
    assert counts == (30,) * 9 and sum(fractions) == pytest.approx(1.0)
    assert fractions[:6] == pytest.approx((0.1 / 6,) * 6) and fractions[6:] == pytest.approx((0.3,) * 3)
    assert len(chain_mesh(8)) == 17 and len(chain_mesh(4, refinement=1.5)) == 9 + 4
    with pytest.raises(ValueError, match="sum to 1"):
        check_mesh(((0.5, 30), (0.4, 30)))
    with pytest.raises(ValueError, match="node count"):
        check_mesh(((1.0, 1),))
    with pytest.raises(ValueError, match="pairs"):
        check_mesh((30, 30))
    with pytest.raises(ValueError, match="refinement"):
        chain_mesh(4, refinement=0.0)
    with pytest.raises(ValueError, match="ending must be one of 'strict', 'acceptable', got 'loose'"):
        solve_chain_rendezvous(4, ending="loose", progress=False)


def test_two_links_give_the_two_link_optimum_from_another_start():
    two = nominal_optimum()
    chain = solve_chain_rendezvous(2, progress=False)
    # Another mesh (five segments of 30 nodes, two in the first 10 %, against one of 90): the same optimum, J
    # 5.1e-6 lower and t_f 7e-4 s earlier (the start's segments resolve the hanging cable's first seconds).
    assert chain.cost == pytest.approx(two.cost, abs=1e-5)
    assert chain.final_time == pytest.approx(two.final_time, abs=2e-3)
    # From controls 10 % off (flown on the chain: a start that meets the dynamics and misses the target), the
    # same optimum: the N-link NLP finds it, not only keeps it.
    off = dataclasses.replace(two, controls=0.9 * two.controls)
    again = solve_chain_rendezvous(2, guess=off, progress=False)
    assert again.cost == pytest.approx(chain.cost, abs=1e-9)
    assert again.verify()["max_error_percent"] < 3e-5  # 9.2e-6 % reached


def test_three_links_converge_with_the_mesh_and_re_integrate():
    solution = solve_chain_rendezvous(3, ending="strict", progress=False)
    refined = solve_chain_rendezvous(3, meshes=(chain_mesh(3, refinement=1.5),), ending="strict", progress=False)
    # Solved apart from the same start to IPOPT's strict ending, J and t_f moved by 7e-11 and 2.8e-7 s when both
    # segment counts were raised 1.5 times.
    assert refined.cost == pytest.approx(solution.cost, abs=5e-10)
    assert refined.final_time == pytest.approx(solution.final_time, abs=2e-6)
    check = solution.verify()
    assert check["max_error_percent"] < 1e-5 and check["tip_miss"] < 1e-4  # 1.5e-6 % and 2.2e-6 m reached
    np.testing.assert_allclose(chain_tip_position(solution.states[-1], 3), model.TARGET_POSITION, atol=1e-6)
    assert np.all(solution.states[-1, 5 + 3:] == pytest.approx(0.0, abs=1e-9))  # every link's rate and the reel's
    # A bending cable is a cheaper rendezvous than the straight lower link (2.98080): a flexible tip swings.
    assert solution.cost < nominal_optimum().cost - 0.01
    # The default ending, at IPOPT's acceptable level (what eight links need), stops short of the strict one by
    # about its 1e-6 a step in J: 6.9e-9 above it here, t_f 5.5e-5 s off.
    acceptable = solve_chain_rendezvous(3, progress=False)
    assert acceptable.stages[0]["status"] == "Solved_To_Acceptable_Level"
    assert 0.0 <= acceptable.cost - solution.cost < 3e-8
    assert acceptable.final_time == pytest.approx(solution.final_time, abs=1e-4)


def test_the_table_command_writes_a_row_per_link_count(tmp_path, capsys):
    from baselines.chain_optimum import TABLE_COLUMNS, main

    output = tmp_path / "table.csv"
    main(["--links", "2", "--no-refine", "--output", str(output)])
    text = output.read_text()
    assert text.splitlines()[0] == ",".join(TABLE_COLUMNS)
    row = dict(zip(TABLE_COLUMNS, text.splitlines()[1].split(",")))
    assert int(row["links"]) == 2 and int(row["segments"]) == 5 and int(row["unknowns"]) == 155 * 13 + 1
    assert float(row["cost_J"]) == pytest.approx(nominal_optimum().cost, abs=1e-5)
    assert float(row["reintegration_max_error_percent"]) < 2e-5  # 5.8e-6 % reached
    assert row["refined_cost_J"] == "nan" and "| 2 | 41.39" in capsys.readouterr().out
