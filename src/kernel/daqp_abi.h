// The part of daqp's C interface the kernel calls, as daqp 0.11.0 defines it (daqp: MIT
// licence, Daniel Arnström; types.h and api.h). The daqp wheel ships no headers but exports
// these functions from its extension module; wbik.kernel resolves them there at import
// (bind_daqp) once the installed daqp's version is DAQP_ABI_VERSION, else wbik calls daqp
// through its Python `solve`. The same C function either way, so the same numbers.
#pragma once

#define DAQP_ABI_VERSION "0.11.0"

extern "C" {

typedef struct {
  int n;   // variables
  int m;   // constraints: ms simple bounds, then m - ms rows of A
  int ms;
  double *H, *f;              // cost 1/2 x'Hx + f'x (H row-major n x n)
  double *A;                  // (m - ms) x n, row-major
  double *bupper, *blower;    // m values: [ub; upper], [lb; lower]
  int *sense;                 // m flags: 0 inequality, 5 equality
  int *break_points;          // hierarchical problems (unused: NULL)
  int nh;
  int problem_type;           // 0 QP
} DAQPProblem;

typedef struct {
  double primal_tol, dual_tol, zero_tol, pivot_tol, progress_tol;
  int cycle_tol, iter_limit;
  double fval_bound;
  double eps_prox, eta_prox;
  double rho_soft;
  double rel_subopt, abs_subopt;
  double sing_tol, refactor_tol, time_limit;
  double w_soft;
  int eq_reduction;
  int presolve;
} DAQPSettings;

typedef struct {
  double *x, *lam;
  double fval, soft_slack;
  int exitflag, iter, nodes;  // exitflag > 0: solved
  double solve_time, setup_time;
} DAQPResult;

typedef void (*DaqpQuadprog)(DAQPResult *, DAQPProblem *, DAQPSettings *);
typedef void (*DaqpDefaultSettings)(DAQPSettings *);

}  // extern "C"
