"""Generic numerics against closed forms: collocation and pseudo-arclength continuation."""

from dataclasses import replace

import numpy as np
import pytest

from shimmy_cli.numerics import continuation as cont
from shimmy_cli.numerics.collocation import PeriodicMesh, lagrange_derivative_matrix


def test_lagrange_derivative_is_exact_for_polynomials():
    nodes = np.linspace(0, 1, 5)
    D = lagrange_derivative_matrix(nodes)
    np.testing.assert_allclose(D @ nodes**4, 4 * nodes**3, atol=1e-11)


@pytest.mark.parametrize("degree", [2, 3, 4])
def test_periodic_differentiation_converges_at_the_degree(degree):
    errors = []
    for m in (16, 32, 64):
        mesh = PeriodicMesh(m, degree)
        th = mesh.points
        u = np.sin(2 * np.pi * th) + 0.3 * np.cos(6 * np.pi * th)
        du = 2 * np.pi * np.cos(2 * np.pi * th) - 0.3 * 6 * np.pi * np.sin(6 * np.pi * th)
        errors.append(np.max(np.abs(mesh.differentiation_matrix() @ u - du)))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(orders > degree - 0.4), orders


def test_block_structure_of_the_differentiation_matrix():
    D = PeriodicMesh(4, 3).differentiation_matrix()
    assert D.shape == (12, 12)
    np.testing.assert_allclose(D.sum(axis=1), 0.0, atol=1e-12)  # constants have no derivative
    assert D[1, 5] == 0.0 and D[1, 0] != 0.0 and D[0, 11] != 0.0  # blocks, wrapping at the period


def test_evaluate_interpolates_between_mesh_points():
    mesh = PeriodicMesh(10, 4)
    u = np.cos(2 * np.pi * mesh.points)
    theta = np.array([0.0123, 0.5, 0.987, 1.25])
    np.testing.assert_allclose(mesh.evaluate(u, theta), np.cos(2 * np.pi * theta), atol=1e-6)
    np.testing.assert_allclose(mesh.evaluate(u, mesh.points), u, atol=1e-14)


def test_continuation_follows_a_circle_through_both_folds():
    """x² + λ² = 1 from (x, λ) = (-1, 0) towards λ > 0: the turning points in λ are (0, ±1)."""

    def F(u):
        return np.array([u[0] ** 2 + u[1] ** 2 - 1.0])

    opts = cont.ContinuationOptions(step=0.05, step_max=0.2, max_points=60, p_min=-2, p_max=2)
    branch = cont.continue_branch(cont.FunctionProblem(F), [-1.0], 0.0, [0.0, 1.0], opts)
    u = branch.u
    np.testing.assert_allclose(np.hypot(u[:, 0], u[:, 1]), 1.0, atol=1e-8)
    folds = np.array([pt.u for pt in branch.points if pt.kind == "fold"])
    # every lap turns at the top (0, 1) first, then at the bottom (0, -1), nowhere else
    assert len(folds) >= 2 and branch.status == cont.Status.MAX_POINTS
    expected = np.array([[0.0, 1.0 if k % 2 == 0 else -1.0] for k in range(len(folds))])
    np.testing.assert_allclose(folds, expected, atol=1e-6)


class Stopping(cont.FunctionProblem):
    """Stops the branch once x > 0.2."""

    def stop(self, x, p):
        return x[0] > 0.2


def test_continuation_records_leaving_the_window_and_stops():
    def F(u):  # x = λ³ - λ: a cubic with folds at λ = ±1/√3 in x, none in λ
        return np.array([u[0] - u[1] ** 3 + u[1]])

    opts = cont.ContinuationOptions(step=0.05, p_min=-1.5, p_max=1.5, max_points=500)
    branch = cont.continue_branch(cont.FunctionProblem(F), [0.0], 0.0, [-1.0, 1.0], opts)
    assert branch.points[-1].kind == "boundary" and branch.u[-1, 1] > 1.5
    assert not any(pt.kind == "fold" for pt in branch.points)
    stopped = cont.continue_branch(Stopping(F), [0.0], 0.0, [-1.0, 1.0], opts)
    assert stopped.points[-1].kind == "stop" and stopped.u[-1, 0] > 0.2


def test_newton_failure_ends_the_branch_without_crashing():
    def F(u):  # x² = 1 - λ turns back at λ = 1 (a fold); no solutions left of x = -0.5 (Newton fails)
        return np.array([u[0] ** 2 + u[1] - 1.0]) if u[0] > -0.5 else np.array([np.nan])

    opts = cont.ContinuationOptions(step=0.1, max_points=40)
    branch = cont.continue_branch(cont.FunctionProblem(F), [1.0], 0.0, [-1.0, 1.0], opts)
    kinds = [pt.kind for pt in branch.points]
    assert branch.status == cont.Status.STEP_TOO_SMALL and kinds[-1] == "end"
    assert -0.5 < branch.u[-1, 0] < -0.5 + opts.step_max  # it got as far as the curve goes
    assert "fold" in kinds
    fold = branch.points[kinds.index("fold")].u
    assert fold[1] == pytest.approx(1.0, abs=1e-6)  # located, not just detected


def test_scaled_continuation_gives_the_same_curve():
    def F(u):  # ellipse with very different axes: x = 1e-3 cos, λ = sin
        return np.array([(u[0] / 1e-3) ** 2 + u[1] ** 2 - 1.0])

    opts = cont.ContinuationOptions(step=0.05, step_max=0.1, max_points=40, scale=(1e-3, 1.0))
    branch = cont.continue_branch(cont.FunctionProblem(F), [1e-3], 0.0, [0.0, 1.0], opts)
    u = branch.u
    np.testing.assert_allclose((u[:, 0] / 1e-3) ** 2 + u[:, 1] ** 2, 1.0, atol=1e-8)
    steps = np.hypot(np.diff(u[:, 0]) / 1e-3, np.diff(u[:, 1]))
    assert steps.max() < 0.11  # the step is measured in the scaled metric
    assert any(pt.kind == "fold" for pt in branch.points)


def _corner_problem(F):
    return cont.FunctionProblem(lambda u: np.array(F(u)))


def test_continuation_passes_a_right_angle_corner():
    # x2 = |x1|, λ = x1 + x2: λ = 0 for x1 < 0, then λ = 2 x1; the corner at the origin
    # (directions (1, -1, 0) and (1, 1, 2): 90°). The hyperplane corrector cannot pass it.
    def F(u):
        return [u[1] - abs(u[0]), u[0] + u[1] - u[2]]

    opts = cont.ContinuationOptions(step=0.05, step_max=0.1, max_points=80, p_max=1.5)
    plain = cont.continue_branch(_corner_problem(F), [-0.5, 0.5], 0.0, [1, -1, 0], replace(opts, corners=False))
    assert plain.status == cont.Status.STEP_TOO_SMALL and np.abs(plain.u[-1]).max() < 1e-3  # stuck at the corner
    branch = cont.continue_branch(_corner_problem(F), [-0.5, 0.5], 0.0, [1, -1, 0], opts)
    assert branch.status == cont.Status.WINDOW
    kinks = [pt for pt in branch.points if pt.kind == "kink"]
    assert len(kinks) == 1 and not kinks[0].smooth
    assert np.linalg.norm(kinks[0].u) < 4 * opts.step_min  # located at the corner
    after = branch.u[[i for i, pt in enumerate(branch.points) if pt.u[0] > 1e-9]]
    np.testing.assert_allclose(after[:, 1], after[:, 0], atol=1e-8)  # on the second piece
    np.testing.assert_allclose(after[:, 2], 2 * after[:, 0], atol=1e-8)
    assert not any(pt.kind == "fold" for pt in branch.points)


@pytest.mark.parametrize("sharpness", [1.0, 6.0])
def test_continuation_turns_at_a_nonsmooth_fold(sharpness):
    # x2 = c |x1|, λ = 1 - x2: λ rises to 1 at the corner x1 = 0 and falls again (a fold at a
    # kink); c = 6 makes a hairpin (the two pieces 13° apart), as on the shimmy branches.
    def F(u):
        return [u[1] - sharpness * abs(u[0]), u[2] + u[1] - 1.0]

    x1 = -0.3 / sharpness
    opts = cont.ContinuationOptions(step=0.02, step_max=0.05, max_points=200, p_min=0.0)
    branch = cont.continue_branch(_corner_problem(F), [x1, 0.3], 0.7, [1, -sharpness, sharpness], opts)
    assert branch.status == cont.Status.WINDOW
    folds = [pt for pt in branch.points if pt.kind == "fold"]
    assert len(folds) == 1 and not folds[0].smooth
    assert folds[0].p == pytest.approx(1.0, abs=4 * opts.step_min * sharpness)
    assert branch.points[-1].x[0] > 0  # came down the other side
    u = branch.u
    np.testing.assert_allclose(u[:, 1], sharpness * np.abs(u[:, 0]), atol=1e-8)


def test_corner_pass_finds_nothing_where_the_branch_just_ends():
    # beyond x = 0.5 there are no solutions at all: the sphere corrector must not invent a branch
    def F(u):
        return np.array([u[0] - u[1]]) if u[0] < 0.5 else np.array([np.nan])

    branch = cont.continue_branch(cont.FunctionProblem(F), [0.0], 0.0, [1.0, 1.0], cont.ContinuationOptions(step=0.1))
    assert branch.status == cont.Status.STEP_TOO_SMALL and branch.points[-1].kind == "end"
    assert 0.49 < branch.u[-1, 0] < 0.5


def test_newton_stall_gives_up_early_where_no_root_exists_and_changes_nothing_where_one_does():
    """x² + 1 = 0 has no real root (Newton wanders without ever halving |F| for long); x² = 2
    converges to √2 in the same iterations with and without the stall rule."""
    from shimmy_cli.numerics.newton import NewtonOptions, newton

    def jac(x):
        return np.array([[2 * x[0]]])

    lost = newton(lambda x: x**2 + 1, jac, np.array([0.3]), NewtonOptions(max_iter=50, stall=2))
    assert not lost.converged and lost.iterations < 50
    plain = newton(lambda x: x**2 - 2, jac, np.array([3.0]), NewtonOptions(tol=1e-14, max_iter=50))
    stalled = newton(lambda x: x**2 - 2, jac, np.array([3.0]), NewtonOptions(tol=1e-14, max_iter=50, stall=2))
    assert stalled.converged and abs(stalled.x[0] - np.sqrt(2)) < 1e-14
    assert stalled.iterations == plain.iterations
    with pytest.raises(ValueError, match="stall"):
        NewtonOptions(stall=0)


def test_newton_with_reused_jacobians_finds_the_same_root_with_fewer_jacobians():
    """A chord method on a 3 x 3 system (x_i³ + x_i - c_i coupled weakly): reuse = 4 reaches the
    root Newton reaches, to 1e-12, forming fewer Jacobians; the root is checked by its residual."""
    from shimmy_cli.numerics.newton import NewtonOptions, newton

    c = np.array([2.0, 10.0, 0.5])
    A = np.array([[0.0, 0.1, 0.0], [0.1, 0.0, 0.1], [0.0, 0.1, 0.0]])
    count = []

    def F(x):
        return x**3 + x + A @ x - c

    def J(x):
        count.append(1)
        return np.diag(3 * x**2 + 1) + A

    plain = newton(F, J, np.array([1.2, 2.0, 0.4]), NewtonOptions(tol=1e-13, max_iter=30))
    n_plain, count[:] = len(count), []
    chord = newton(F, J, np.array([1.2, 2.0, 0.4]), NewtonOptions(tol=1e-13, max_iter=30, reuse=4))
    assert plain.converged and chord.converged and np.max(np.abs(F(chord.x))) <= 1e-13
    assert np.allclose(chord.x, plain.x, atol=1e-12) and len(count) < n_plain
    with pytest.raises(ValueError, match="reuse"):
        NewtonOptions(reuse=0)


def test_bracketed_roots_agree_with_brent_on_each_bracket():
    from scipy.optimize import brentq

    from shimmy_cli.numerics.roots import bracketed_roots

    funcs = [np.cos, lambda x: x**3 - 2, lambda x: np.exp(x) - 5, lambda x: np.tanh(50 * (x - 0.3)), lambda x: x - 1]
    lo, hi = np.array([1.0, 0.0, 0.0, -1.0, 1.0]), np.array([2.0, 3.0, 4.0, 2.0, 3.0])

    def f(x, k):
        return np.array([funcs[j](v) for v, j in zip(np.atleast_1d(x), np.atleast_1d(k), strict=True)])

    roots = bracketed_roots(f, lo, hi, xtol=1e-14, rtol=1e-14)
    expected = [brentq(g, a, b, xtol=1e-14, rtol=1e-14) for g, a, b in zip(funcs[:4], lo, hi, strict=False)]
    assert np.allclose(roots, [*expected, 1.0], rtol=1e-13)  # a root at a bracket's end is that end
    assert np.isnan(bracketed_roots(f, [0.0], [1.0])[0])  # cos has no sign change on [0, 1]


def test_scalar_brentq_agrees_with_scipys_and_refuses_no_sign_change():
    from scipy.optimize import brentq as scipy_brentq

    from shimmy_cli.numerics.roots import brentq

    for g, a, b in [(np.cos, 1.0, 2.0), (lambda x: x**3 - 2, 0.0, 3.0), (lambda x: np.tanh(50 * (x - 0.3)), -1.0, 2.0)]:
        assert brentq(g, a, b, xtol=1e-12, rtol=1e-12) == pytest.approx(scipy_brentq(g, a, b, xtol=1e-12), abs=1e-11)
    with pytest.raises(ValueError, match="change sign"):
        brentq(np.cos, 0.0, 1.0)


def test_zeros_inside_counts_known_zeros_and_refuses_one_on_the_contour():
    """The argument-principle count against functions whose zeros are known: a polynomial with
    zeros inside, outside and very near the edge, e^z - 1 (zeros 2πik: many turns per edge),
    and a zero on the edge itself (no count)."""
    from shimmy_cli.numerics.roots import zeros_inside

    square = [-1 - 1j, 1 - 1j, 1 + 1j, -1 + 1j]
    zeros = [0.3 + 0.2j, 0.3 - 0.2j, 0.999 + 0.5j, 1.001, -5.0, 0.0]  # 4 inside (one 1e-3 from the edge)

    def poly(z):
        return np.prod([z - w for w in zeros], axis=0)

    assert zeros_inside(poly, square, 8) == 4
    assert zeros_inside(lambda z: poly(z) ** 2, square, 8) == 8  # multiplicity
    box = [-1 - 20j, 1 - 20j, 1 + 20j, -1 + 20j]  # zeros at 0, ±2πi, ±4πi, ±6πi
    assert zeros_inside(lambda z: np.exp(z) - 1, box, 4) == 7
    assert zeros_inside(lambda z: z - 1.0, square, 8) is None  # a zero on the right edge


class ToyHopfBranch(cont.FunctionProblem):
    """Cycles of amplitude |r| on p = 1 - r² (a Hopf point at r = 0, p = 1, where the branch
    turns in p and goes on as its own mirror image r < 0): the branch's stop condition is the
    amplitude back below 0.01."""

    def stop(self, x, p):
        return abs(x[0]) < 0.01


class ToyHopfBranchMirrored(cont.FunctionProblem):
    """The same branch seen only through its mirror test (no amplitude stop): the sign of r
    flips between two points where the step passes r = 0."""

    def crossed(self, x_old, x_new):
        return x_old[0] * x_new[0] < 0


def test_a_branch_that_returns_to_zero_amplitude_ends_at_its_hopf_point():
    """Before, the fold located at r ≈ 1e-8 was recorded as a fold and the branch went on
    through zero amplitude, retracing its cycles as their mirror images."""

    def F(u):
        return np.array([u[1] - 1.0 + u[0] ** 2])

    opts = cont.ContinuationOptions(step=0.07, step_max=0.3, max_points=200, p_min=0.0, p_max=2.0)
    branch = cont.continue_branch(ToyHopfBranch(F), [0.8], 0.36, [-1.0, 0.0], opts)
    assert branch.status == cont.Status.STOPPED and branch.points[-1].kind == "stop"
    assert abs(branch.u[-1, 0]) < 0.01 and branch.u[-1, 1] == pytest.approx(1.0, abs=1e-4)
    assert np.all(branch.u[:, 0] > -1e-6)  # never onto the mirror side
    assert not any(pt.kind == "fold" for pt in branch.points)
    # a step that jumps over r = 0 without a fold located between: ends at the point before
    line = ToyHopfBranchMirrored(lambda u: np.array([u[1] - 0.5 * u[0] - 0.3]))
    mirrored = cont.continue_branch(line, [0.8], 0.7, [-1.0, -0.5], opts)
    assert mirrored.status == cont.Status.STOPPED and mirrored.points[-1].kind == "stop"
    assert mirrored.u[-1, 0] > 0 and np.all(mirrored.u[:, 0] > 0)
