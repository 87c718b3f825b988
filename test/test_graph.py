# Copyright 2026 The multiagent_ptc Authors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""CommunicationGraph: the paper's graph, Lemma 1, and rejection of bad graphs."""

import math

from multiagent_ptc.core.errors import ConfigError
from multiagent_ptc.core.graph import CommunicationGraph
import numpy as np
import pytest

PAPER_A = [[0, 0, 0], [1, 0, 0], [2, 0, 0]]
PAPER_B = [1, 0, 0]


@pytest.fixture
def paper_graph():
    return CommunicationGraph(np.array(PAPER_A, dtype=float), np.array(PAPER_B, dtype=float))


def random_spanning_graph(rng, N, extra=0.3, cycles=True):
    """
    Return a random weighted digraph.

    With a directed spanning tree rooted at a pinned follower.
    """
    order = rng.permutation(N)
    A = np.zeros((N, N))
    for k in range(1, N):
        child, parent = order[k], order[rng.integers(0, k)]
        A[child, parent] = rng.uniform(0.1, 3.0)  # child hears parent
    for i in range(N):
        for j in range(N):
            if i != j and A[i, j] == 0 and rng.random() < extra:
                if not cycles and np.where(order == j)[0][0] > np.where(order == i)[0][0]:
                    continue
                A[i, j] = rng.uniform(0.1, 3.0)
    b = np.where(rng.random(N) < 0.3, rng.uniform(0.1, 2.0, N), 0.0)
    b[order[0]] = rng.uniform(0.1, 2.0)
    return A, b


# --------------------------------------------------------------------------- paper graph


def test_paper_laplacian(paper_graph):
    np.testing.assert_array_equal(paper_graph.laplacian, [[0, 0, 0], [-1, 1, 0], [-2, 0, 2]])


def test_paper_in_degree_and_neighbours(paper_graph):
    np.testing.assert_array_equal(paper_graph.in_degree, [0, 1, 2])
    assert paper_graph.in_neighbours == ((), (0,), (0,))
    assert paper_graph.size == 3
    np.testing.assert_array_equal(paper_graph.pinning_matrix, np.diag([1.0, 0.0, 0.0]))
    assert paper_graph.out_neighbours(0) == (1, 2)
    assert paper_graph.out_neighbours(1) == ()
    assert paper_graph.unreachable_followers() == []


def test_paper_min_singular_value(paper_graph):
    M = np.array([[1.0, 0, 0], [-1, 1, 0], [-2, 0, 2]])  # L + B written out by hand
    expected = np.linalg.svd(M)[1].min()
    assert paper_graph.min_singular_value() == pytest.approx(expected, rel=1e-12)
    assert paper_graph.min_singular_value() > 0
    # independently: sqrt of the smallest eigenvalue of M^T M
    assert paper_graph.min_singular_value() == pytest.approx(
        math.sqrt(np.linalg.eigvalsh(M.T @ M).min()), rel=1e-9
    )


def test_paper_graph_has_no_cycle(paper_graph):
    assert paper_graph.has_cycle() is False


def test_two_cycle_detected():
    g = CommunicationGraph(np.array([[0.0, 1.0], [1.0, 0.0]]), np.array([1.0, 0.0]))
    assert g.has_cycle() is True


def test_three_cycle_detected():
    A = np.array([[0.0, 0, 1], [1, 0, 0], [0, 1, 0]])
    assert CommunicationGraph(A, np.array([1.0, 0, 0])).has_cycle() is True


# --------------------------------------------------------------------------- Lemma 1


@pytest.mark.parametrize('seed', range(6))
def test_lemma1_bound_on_random_graphs(seed):
    rng = np.random.default_rng(seed)
    N = int(rng.integers(2, 7))
    n = int(rng.integers(1, 4))
    A, b = random_spanning_graph(rng, N)
    g = CommunicationGraph(A, b)
    H = g.laplacian + g.pinning_matrix
    sig = g.min_singular_value()
    assert sig > 0
    assert sig == pytest.approx(np.linalg.svd(H, compute_uv=False).min(), rel=1e-12)
    for _ in range(20):
        y = rng.normal(size=N * n)
        yd = rng.normal(size=n)
        e = y - np.tile(yd, N)
        z1 = np.kron(H, np.eye(n)) @ e
        # z1 agrees with the per-agent form sum_j a_ij (y_i - y_j) + b_i (y_i - y_d)  (eq. 16)
        Y = y.reshape(N, n)
        z_loop = np.array(
            [sum(A[i, j] * (Y[i] - Y[j]) for j in range(N)) + b[i] * (Y[i] - yd) for i in range(N)]
        )
        np.testing.assert_allclose(z1.reshape(N, n), z_loop, atol=1e-12)
        assert np.linalg.norm(e) <= np.linalg.norm(z1) / sig * (1 + 1e-9) + 1e-12


# --------------------------------------------------------------------------- accepted graphs


def test_chain_accepted():
    N = 5
    A = np.zeros((N, N))
    for i in range(1, N):
        A[i, i - 1] = 1.0
    b = np.zeros(N)
    b[0] = 1.0
    g = CommunicationGraph(A, b)
    assert g.in_neighbours == ((),) + tuple((i - 1,) for i in range(1, N))
    assert not g.has_cycle()
    assert g.min_singular_value() > 0


def test_star_accepted():
    N = 5
    A = np.zeros((N, N))
    A[1:, 0] = 1.0
    b = np.zeros(N)
    b[0] = 0.5
    g = CommunicationGraph(A, b)
    assert g.out_neighbours(0) == (1, 2, 3, 4)
    assert not g.has_cycle()
    assert g.min_singular_value() > 0


@pytest.mark.parametrize('seed', range(4))
def test_random_spanning_tree_graph_accepted(seed):
    rng = np.random.default_rng(100 + seed)
    A, b = random_spanning_graph(rng, 6, extra=0.4)
    g = CommunicationGraph(A, b)
    assert g.unreachable_followers() == []
    assert g.min_singular_value() > 0


@pytest.mark.parametrize('seed', range(3))
def test_random_acyclic_graph_has_no_cycle(seed):
    rng = np.random.default_rng(200 + seed)
    A, b = random_spanning_graph(rng, 6, extra=0.5, cycles=False)
    assert CommunicationGraph(A, b).has_cycle() is False


def test_inputs_are_stored_as_float_arrays():
    g = CommunicationGraph(PAPER_A, PAPER_B)  # plain lists are accepted too
    assert g.adjacency.dtype == float and g.pinning.dtype == float


# --------------------------------------------------------------------------- rejected graphs


def _reject(A, b):
    with pytest.raises(ConfigError) as info:
        CommunicationGraph(np.asarray(A, dtype=float), np.asarray(b, dtype=float))
    msg = str(info.value)
    assert '\n' not in msg
    return info.value, msg


@pytest.mark.parametrize(
    'A, b, field',
    [
        pytest.param([[0, 0, 0], [1, 0, 0]], [1, 0], 'graph.adjacency', id='non-square-2x3'),
        pytest.param([0, 1, 0], [1, 0, 0], 'graph.adjacency', id='one-dimensional'),
        pytest.param(np.zeros((0, 0)), [], 'graph.adjacency', id='empty'),
        pytest.param(
            [[0, 0, 0], [-1, 0, 0], [2, 0, 0]], PAPER_B, 'graph.adjacency', id='negative-weight'
        ),
        pytest.param(
            [[0, 0, 0], [float('nan'), 0, 0], [2, 0, 0]],
            PAPER_B,
            'graph.adjacency',
            id='nan-weight',
        ),
        pytest.param(
            [[0, 0, 0], [float('inf'), 0, 0], [2, 0, 0]],
            PAPER_B,
            'graph.adjacency',
            id='inf-weight',
        ),
        pytest.param(
            [[0, 0, 0], [1, 1, 0], [2, 0, 0]], PAPER_B, 'graph.adjacency', id='self-loop'
        ),
        pytest.param(PAPER_A, [1, 0], 'graph.pinning', id='pinning-too-short'),
        pytest.param(PAPER_A, [1, 0, 0, 0], 'graph.pinning', id='pinning-too-long'),
        pytest.param(PAPER_A, [1, -1, 0], 'graph.pinning', id='negative-pinning'),
        pytest.param(PAPER_A, [1, float('nan'), 0], 'graph.pinning', id='nan-pinning'),
        pytest.param(PAPER_A, [0, 0, 0], 'graph', id='no-pinned-agent'),
    ],
)
def test_rejected(A, b, field):
    exc, msg = _reject(A, b)
    assert exc.field == field
    assert field in msg


def test_self_loop_message_mentions_self_loop():
    _, msg = _reject([[0, 0, 0], [1, 1, 0], [2, 0, 0]], PAPER_B)
    assert 'self-loop' in msg


def test_unreachable_follower_is_named_one_based():
    # follower 3 (index 2) hears nobody and is not pinned
    A = [[0, 0, 0], [1, 0, 0], [0, 0, 0]]
    exc, msg = _reject(A, PAPER_B)
    assert exc.field == 'graph'
    assert 'follower(s) 3 are not' in msg


def test_unreachable_follower_in_cycle_not_reached():
    # followers 2 and 3 hear each other but neither hears follower 1 or the leader
    A = [[0, 0, 0], [0, 0, 1], [0, 1, 0]]
    _, msg = _reject(A, PAPER_B)
    assert '2, 3' in msg


def test_edge_direction_matters():
    # follower 1 hears follower 2 (a_12 > 0), but follower 1 is the pinned one: 2 cannot hear
    # anyone
    A = [[0, 1], [0, 0]]
    _, msg = _reject(A, [1, 0])
    assert 'follower(s) 2 are not' in msg


def test_no_pinned_agent_names_every_follower():
    _, msg = _reject(PAPER_A, [0, 0, 0])
    assert '1, 2, 3' in msg
