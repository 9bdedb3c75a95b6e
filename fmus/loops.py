"""Nonlinear algebraic loops: Newton's method in the generated code, derivatives by the
implicit function theorem.

A block of the BLT form that is nonlinear in its unknowns y (an algebraic loop) keeps y as
symbols in every expression of the model (the *implicit form*): its residual g(y, z) = 0 in
y and its knowns z (time, states, inputs, parameters, discrete values and the unknowns of
earlier loops, as symbols too). Two things are done with that form:

- :meth:`Loops.resolve` puts the solutions in, each loop's unknowns as one call of its
  solver (:func:`damped_newton`, code-generated) of its guess and its knowns, the earlier
  loops' calls among them: a function of the model then evaluates each loop once. The
  guess is a symbol (:attr:`Loops.guess`), an input of every generated function: the shell
  keeps the loops' last accepted solution (``loop_values``) and passes it (a warm start, the
  branch a Schmitt trigger is on), the start values before the first;
- :meth:`Loops.jacobian` differentiates in the implicit form, once, explicitly:
  dy/dw = -(dg/dy)^-1 (dg/dw + sum over earlier loops j of dg/dy_j dy_j/dw) at the
  solution (the implicit function theorem), loop after loop in the BLT order. CasADi never
  differentiates through a rootfinder call: doing so nested its forward derivatives one
  level per loop a solution passes through ("fwd1_fwd1_..._loop0 has many inputs"), and
  the generated C of MSL's OpAmps examples grew to megabytes and minutes of gcc.

Expressions handed to :meth:`resolve` must be in the implicit form (the model's unknowns
already replaced by their solution with the loops' unknowns left as symbols); the
substitutions that follow (held values, ``initial()``) reach into the calls' arguments.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

__all__ = ["LOOP_MAX_ITERATIONS", "LOOP_TOLERANCE", "LOOP_HALVINGS", "NonlinearLoop", "Loops", "damped_newton"]

# the solver reports no failure, so every loop also gets a check at each accepted point
# (build_symbolic's asserts: residual above LOOP_TOLERANCE x (1 + max |y|) is an error)
LOOP_MAX_ITERATIONS = 50
LOOP_TOLERANCE = 1e-10
LOOP_HALVINGS = 40  # of a Newton step in the line search (down to 2^-39 of it)
FIRST_ITERATIONS = 4  # of Newton's method as a chain of conditionals (the rest a fold)


def damped_newton(name: str, residual: ca.Function, n: int, n_knowns: int, restart=None) -> ca.Function:
    """``name(y0, z) -> y``: Newton's method on ``residual(y, z) = 0`` from ``y0``, with a
    backtracking line search (deterministic): each step is the Newton step times the first
    of 1, 1/2, 1/4, ... (``LOOP_HALVINGS`` of them) that decreases |g|^2 by Armijo's rule; it
    takes the full step where none does (stopping where the residual is not finite there, or
    where max |g| is within the loop's assert already: its rounding errors); it stops where
    max |g| <= LOOP_TOLERANCE/100 (fast_newton's test before it) or after
    ``LOOP_MAX_ITERATIONS`` steps. A piecewise linear loop (an op-amp's limits)
    that plain Newton cycles on between its saturated pieces converges so. ``restart``: the
    point the same iterations start from again when those from ``y0`` did not converge (the
    loop's start values: ``y0`` is the shell's warm start, the last accepted solution).

    Code-generated as conditionals in C: the first ``FIRST_ITERATIONS`` iterations a chain, each
    calling the next only where it did not stop, the rest a fold of conditionals called only
    where those did not stop; in each iteration the full step first, the other step lengths
    a fold of conditionals called only where it fails (folds that ran every iteration and
    every trial made MSL's ThyristorBehaviourTest 20 times slower; a chain of all of them was
    0.4 MB of C per loop). A call of it is one node of an expression (``never_inline``)."""
    y, z = ca.SX.sym("y", n), ca.SX.sym("z", n_knowns)
    g = residual(y, z)
    jac = ca.jacobian(g, y)
    step = g / jac if n == 1 else ca.solve(jac, g)
    converged = ca.mmax(ca.fabs(g)) <= LOOP_TOLERANCE * 1e-2
    # within the loop's assert (fmus/symbolic.py): where no step decreases |g| further, the
    # rounding errors of g are reached
    accepted = ca.mmax(ca.fabs(g)) <= LOOP_TOLERANCE * (1 + ca.mmax(ca.fabs(y)))
    direction = ca.Function(f"{name}_direction", [y, z], [step, ca.sumsqr(g), converged])
    alpha, d, f0 = ca.SX.sym("alpha"), ca.SX.sym("d", n), ca.SX.sym("f0")
    decreases = ca.Function(f"{name}_decreases", [alpha, y, d, f0, z],
                            [ca.sumsqr(residual(y - alpha * d, z)) <= (1 - 1e-4 * alpha) * f0])
    # no step length decreases |g|: the full step (off a kink of |g| that the line search
    # crawls to), where the residual is finite there; else stop (a singular Jacobian, an exp()
    # overflowing: finite values, the restart or the loop's assert follows)
    full = ca.logic_and(ca.logic_not(accepted), ca.sumsqr(residual(y - d, z)) < ca.inf)  # false for NaN
    fallback = ca.Function(f"{name}_fallback", [y, d, z], [ca.if_else(full, ca.vertcat(y - d, 0.0), ca.vertcat(y, 1.0))])
    Y, D, F0, Z = ca.MX.sym("y", n), ca.MX.sym("d", n), ca.MX.sym("f0"), ca.MX.sym("z", n_knowns)
    # the line search: the full step first; only where it fails, a fold of the other trials
    # (state: step length, found), each a conditional, then the fallback where none is found
    state = ca.MX.sym("s", 2)
    trial = ca.vertcat(ca.if_else(decreases(state[0], Y, D, F0, Z), ca.vertcat(state[0], 1.0),
                                  ca.vertcat(state[0] / 2, 0.0)))
    halvings = LOOP_HALVINGS - 1
    trials = ca.Function(f"{name}_trials", [state, Y, D, F0, Z], [ca.if_else(state[1], state, trial, True)]).fold(halvings)
    found = trials(ca.DM([0.5, 0.0]), ca.repmat(Y, 1, halvings), ca.repmat(D, 1, halvings), ca.repmat(F0, 1, halvings),
                   ca.repmat(Z, 1, halvings))
    shorter = ca.Function(f"{name}_shorter", [Y, D, F0, Z],
                          [ca.if_else(found[1], ca.vertcat(Y - found[0] * D, 0.0), fallback(Y, D, Z), True)])
    search = ca.Function(f"{name}_search", [Y, D, F0, Z],
                         [ca.if_else(decreases(1.0, Y, D, F0, Z), ca.vertcat(Y - D, 0.0), shorter(Y, D, F0, Z), True)])
    # one iteration on (y, stopped): a stopped one kept
    S = ca.MX.sym("s", n + 1)
    d_s, f_s, done_s = direction(S[:n], Z)
    moved = ca.if_else(done_s, ca.vertcat(S[:n], 1.0), search(S[:n], d_s, f_s, Z), True)
    iteration = ca.Function(f"{name}_iteration", [S, Z], [ca.if_else(S[n], S, moved, True)])
    # the first FIRST_ITERATIONS iterations a chain, each calling the next only where it did
    # not stop (a warm start converges in one or two); the rest a fold, called only where those
    # did not stop
    later = LOOP_MAX_ITERATIONS - FIRST_ITERATIONS
    rest = iteration.fold(later)
    iterations = ca.Function(f"{name}_later", [S, Z], [rest(S, ca.repmat(Z, 1, later))])
    for k in range(FIRST_ITERATIONS):
        after = iteration(S, Z)
        iterations = ca.Function(f"{name}_iterations{k}", [S, Z],
                                 [ca.if_else(after[n], after, iterations(after, Z), True)])
    Y0 = ca.MX.sym("y0", n)
    final = iterations(ca.vertcat(Y0, 0.0), Z)[:n]
    if restart is None:
        return ca.Function(name, [Y0, Z], [final], {"never_inline": True})
    # where the solution from y0 has vanished (a Schmitt trigger at its switching point: Newton
    # stalls at a kink of |g| beside it), the same iterations from the start values
    again = ca.Function(f"{name}_again", [Z], [iterations(ca.vertcat(ca.DM(restart), 0.0), Z)[:n]])
    converged_from_y0 = ca.Function(f"{name}_converged", [y, z], [accepted])(final, Z)
    return ca.Function(name, [Y0, Z], [ca.if_else(converged_from_y0, final, again(Z), True)],
                       {"never_inline": True})


@dataclass
class NonlinearLoop:
    """A nonlinear block solved by Newton's method (:func:`damped_newton`) from ``guess``
    (the symbols of the shell's warm start; ``start``: their values before the first solve,
    the unknowns' start values).

    ``unknowns`` are the block's unknowns (symbols), ``residual`` its residual g in them and
    in ``knowns`` (symbols: no other unknown of the model but those of earlier loops).
    """

    names: list[str]
    equations: str
    unknowns: ca.SX
    residual: ca.SX
    knowns: ca.SX
    start: list[float]
    guess: ca.SX
    solver: ca.Function


def _vector(items):
    return ca.vertcat(*items) if items else ca.SX(0, 1)


class Loops:
    """The model's nonlinear loops in BLT order (each one's knowns only earlier loops)."""

    def __init__(self):
        self.loops: list[NonlinearLoop] = []
        self._values = None
        self._sensitivities = {}

    def __iter__(self):
        return iter(self.loops)

    def __len__(self):
        return len(self.loops)

    def add(self, names, equations, unknowns, residual, guess) -> NonlinearLoop:
        """A loop whose residual is in its unknowns and in earlier loops' unknowns and knowns."""
        number = len(self.loops)
        knowns = _vector([s for s in ca.symvar(residual) if not ca.depends_on(unknowns, s)])
        g = ca.Function(f"loop{number}_residual", [unknowns, knowns], [residual])
        solver = damped_newton(f"loop{number}", g, unknowns.numel(), knowns.numel(), [float(v) for v in guess])
        guess_symbols = ca.SX.sym(f"loop{number}_guess", unknowns.numel())
        loop = NonlinearLoop(names, equations, unknowns, residual, knowns, [float(v) for v in guess], guess_symbols,
                             solver)
        self.loops.append(loop)
        self._values = None
        return loop

    @property
    def symbols(self) -> ca.SX:
        """Every loop's unknowns, one vector."""
        return _vector([loop.unknowns for loop in self.loops])

    @property
    def guess(self) -> ca.SX:
        """Every loop's guess (the symbols the solver calls start from), one vector."""
        return _vector([loop.guess for loop in self.loops])

    @property
    def start(self) -> list[float]:
        """The guess before the first solve: the torn unknowns' start values."""
        return [v for loop in self.loops for v in loop.start]

    def values(self) -> ca.SX:
        """Every loop's unknowns as solver calls of (t, x, u, p, d) and the guess (built once)."""
        if self._values is None:
            solved_symbols, solved = [], []
            for loop in self.loops:
                knowns = loop.knowns
                if solved_symbols:
                    knowns = ca.substitute(knowns, ca.vertcat(*solved_symbols), ca.vertcat(*solved))
                value = loop.solver(loop.guess, knowns)
                solved_symbols.append(loop.unknowns)
                solved.append(value)
            self._values = _vector(solved)
        return self._values

    def resolve(self, expr):
        """``expr`` (implicit form) with every loop's unknowns replaced by its solution."""
        if not self.loops or expr.numel() == 0 or not ca.depends_on(expr, self.symbols):
            return expr
        return ca.substitute(expr, self.symbols, self.values())

    def depends(self, expr) -> bool:
        """Whether ``expr`` (implicit form) depends on a loop's unknowns."""
        return bool(self.loops) and expr.numel() > 0 and ca.depends_on(expr, self.symbols)

    def _sensitivity(self, k: int, m: int) -> ca.Function:
        """dy/ds of loop k for m directions: (y, z, dz/ds) -> -(dg/dy)^-1 dg/dz dz/ds, one
        function of the generated code (called, never inlined: an expression that is copied,
        a relation's rate with its held value 0 and 1, copies a call, not the solve)."""
        key = (k, m)
        if key not in self._sensitivities:
            loop = self.loops[k]
            seeds = ca.SX.sym(f"d_loop{k}_knowns", loop.knowns.numel(), m)
            a = ca.jacobian(loop.residual, loop.unknowns)
            b = ca.mtimes(ca.jacobian(loop.residual, loop.knowns), seeds)
            value = -b / a if loop.unknowns.numel() == 1 else -ca.solve(a, b)
            self._sensitivities[key] = ca.Function(f"loop{k}_sensitivity{m}", [loop.unknowns, loop.knowns, seeds],
                                                   [value], {"never_inline": True})
        return self._sensitivities[key]

    def _unknowns_derivative(self, wrt, seed=None):
        """d(every loop's unknowns)/d wrt (times ``seed``, a matrix of directions, if given),
        in the implicit form: the implicit function theorem, loop after loop in BLT order."""
        for k in range(wrt.numel()):
            if not wrt[k].is_symbolic() or ca.depends_on(self.symbols, wrt[k]):
                raise ValueError(f"a loop's derivative with respect to {wrt[k]}: not a known symbol")
        m = wrt.numel() if seed is None else seed.size2()
        done_symbols, done = [], []
        for k, loop in enumerate(self.loops):
            seeds = ca.jacobian(loop.knowns, wrt)  # 0/1: the knowns are symbols
            if seed is not None:
                seeds = ca.mtimes(seeds, seed)
            if done_symbols:
                earlier = ca.vertcat(*done_symbols)
                seeds = seeds + ca.mtimes(ca.jacobian(loop.knowns, earlier), ca.vertcat(*done))
            n = loop.unknowns.numel()
            if seeds.nnz() == 0:
                derivative = ca.SX(n, m)
            else:
                derivative = self._sensitivity(k, m)(loop.unknowns, loop.knowns, ca.densify(seeds))
            done_symbols.append(loop.unknowns)
            done.append(derivative)
        return ca.vertcat(*done) if done else ca.SX(0, m)

    def jacobian(self, expr, wrt, resolve=True):
        """The total derivative d expr / d wrt, the loops' unknowns being functions of
        ``wrt`` (symbols among t, x, u, p; none of them a loop's unknown). ``expr`` is in the
        implicit form; the result is resolved (rootfinder calls) unless ``resolve=False``."""
        result = ca.jacobian(expr, wrt)
        if self.depends(expr):
            result = result + ca.mtimes(ca.jacobian(expr, self.symbols), self._unknowns_derivative(wrt))
        return self.resolve(result) if resolve else result

    def rate(self, expr, states, derivatives, time):
        """d expr / dt along the trajectory, d expr/dx der(x) + d expr/dt, the loops' unknowns
        moving with x and t; resolved. ``derivatives``: der(x), resolved."""
        result = ca.mtimes(ca.jacobian(expr, states), derivatives) + ca.jacobian(expr, time)
        if self.depends(expr):
            seed = ca.vertcat(derivatives, ca.SX(1))
            moving = self._unknowns_derivative(ca.vertcat(states, time), seed)
            result = result + ca.mtimes(ca.jacobian(expr, self.symbols), moving)
        return self.resolve(result)
