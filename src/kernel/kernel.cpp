// wbik._kernel: the per-tick and per-iterate work of wbik in one call each (docs/kernel.md).
// StackKernel writes the rows of the compiled tasks and forms the least-squares QP of a Stack
// and its box (wbik/stack.py gives the formulas, which this mirrors); TaskRows evaluates an
// iterate of converged IK; Integrator steps a Configuration; the free functions serve
// contacts, pose targets, the step's clip and the closed form's branches; CollisionNarrow
// the narrow phase and distance rows of a CollisionScene; Daqp calls daqp's C solver (daqp_abi.h), which
// StackKernel uses for a whole tick in one call (solve, solve_rows, solve_bound_rows: the
// box, general rows, or contact and polygon rows it writes itself) and Hierarchy for all the
// levels of a strict hierarchy, and solves QPs with equality rows eliminated first
// (Daqp.reduce).
//
// The kernel works on the very pinocchio::Model and Data that wbik's Python side holds (taken
// from Pinocchio's boost.python objects, never copied or rebuilt).

#include <boost/python.hpp>

#include <Eigen/Cholesky>

#include <pinocchio/algorithm/center-of-mass.hpp>
#include <pinocchio/algorithm/geometry.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/collision/broadphase-callbacks.hpp>
#include <pinocchio/collision/broadphase-manager.hpp>
#include <pinocchio/collision/collision.hpp>
#include <pinocchio/collision/distance.hpp>
#include <pinocchio/spatial/explog.hpp>
#include <pinocchio/spatial/skew.hpp>

#include <coal/BVH/BVH_model.h>
#include <coal/broadphase/broadphase_dynamic_AABB_tree.h>
#include <coal/shape/geometric_shapes.h>

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include "daqp_abi.h"

#include <dlfcn.h>

#include <unistd.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstring>
#include <exception>
#include <functional>
#include <memory>
#include <mutex>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

namespace nb = nanobind;
namespace bp = boost::python;

using Model = pinocchio::Model;
using Data = pinocchio::Data;
using RowMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using RowMap = Eigen::Map<RowMatrix>;
using VectorMap = Eigen::Map<Eigen::VectorXd>;
using Rotation = Eigen::Matrix<double, 3, 3, Eigen::RowMajor>;

// numpy's ndarray type, numpy.empty and the dtypes the kernel makes arrays of (set at import,
// held for the module's lifetime)
PyTypeObject *numpy_ndarray = nullptr;
PyObject *numpy_empty = nullptr, *numpy_float64 = nullptr, *numpy_int64 = nullptr;

// A C-contiguous numpy array's values, as the kernel's arguments take them (a view, never a
// copy). An exact numpy.ndarray of the right dtype is read through the buffer protocol: a
// few ns, where nanobind's ndarray import (through DLPack) costs ~120 ns an array, and a tick
// takes several. Anything else goes through that import (which converts what it can).
// The view holds a reference to the array, which keeps its memory (numpy refuses to resize an
// array that is referenced).
template <class T, int Dims>
struct NanobindArray {
  using type = nb::ndarray<T, nb::ndim<Dims>, nb::c_contig, nb::device::cpu>;
};
template <class T>
struct NanobindArray<T, -1> {
  using type = nb::ndarray<T, nb::c_contig, nb::device::cpu>;
};

template <class T, int Dims = -1>
class Array {
 public:
  using Fallback = typename NanobindArray<T, Dims>::type;
  using Scalar = std::remove_const_t<T>;

  Array() = default;
  T *data() const { return data_; }
  size_t size() const { return size_; }
  size_t ndim() const { return ndim_; }
  size_t shape(size_t i) const { return shape_[i]; }

  // Whether src is read (false: neither an array of this kind nor one nanobind converts;
  // an array written to is never converted: the writes would go to a copy).
  bool load(nb::handle src, uint8_t flags, nb::detail::cleanup_list *cleanup) noexcept {
    if (numpy_ndarray != nullptr && Py_TYPE(src.ptr()) == numpy_ndarray && read(src))
      return true;
    if constexpr (!std::is_const_v<T>) flags &= ~uint8_t(nb::detail::cast_flags::convert);
    nb::detail::make_caster<Fallback> caster;
    if (!caster.from_python(src, flags, cleanup)) return false;
    const Fallback &a = caster.value;
    if (a.ndim() > MAX_DIMS) return false;
    fallback_ = a;
    data_ = a.data();
    set_shape(a.ndim(), [&](size_t i) { return size_t(a.shape(i)); });
    return true;
  }

 private:
  static constexpr size_t MAX_DIMS = 4;

  bool read(nb::handle src) noexcept {
    Py_buffer view;
    const int request = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT |
                        (std::is_const_v<T> ? 0 : PyBUF_WRITABLE);
    if (PyObject_GetBuffer(src.ptr(), &view, request) != 0) {
      PyErr_Clear();
      return false;
    }
    const bool ok = view.itemsize == Py_ssize_t(sizeof(Scalar)) && view.format != nullptr &&
                    std::strlen(view.format) == 1 && is_format(view.format[0]) &&
                    size_t(view.ndim) <= MAX_DIMS && (Dims < 0 || view.ndim == Dims);
    if (ok) {
      owner_ = nb::borrow(src);
      data_ = static_cast<T *>(view.buf);
      set_shape(size_t(view.ndim), [&](size_t i) { return size_t(view.shape[i]); });
    }
    PyBuffer_Release(&view);  // (the reference kept holds the memory)
    return ok;
  }

  template <class Shape>
  void set_shape(size_t ndim, Shape shape) {
    ndim_ = ndim;
    size_ = 1;
    for (size_t i = 0; i < ndim; ++i) size_ *= (shape_[i] = shape(i));
  }

  // whether c is a buffer protocol format character of T
  static bool is_format(char c) {
    if constexpr (std::is_same_v<Scalar, double>) return c == 'd';
    if constexpr (std::is_same_v<Scalar, int>) return c == 'i';
    if constexpr (std::is_same_v<Scalar, int64_t>) return c == 'l' || c == 'q';
    return false;
  }

  nb::object owner_;    // the array read through the buffer protocol, or
  Fallback fallback_;  // the one nanobind imported (a converted copy, when it made one)
  T *data_ = nullptr;
  size_t size_ = 0, ndim_ = 0;
  std::array<size_t, MAX_DIMS> shape_{};
};

namespace nanobind::detail {
template <class T, int Dims>
struct type_caster<Array<T, Dims>> {
  using Viewed = Array<T, Dims>;
  NB_TYPE_CASTER(Viewed, const_name("numpy.ndarray"))
  bool from_python(handle src, uint8_t flags, cleanup_list *cleanup) noexcept {
    return value.load(src, flags, cleanup);
  }
};
}  // namespace nanobind::detail

// numpy arrays the Stack owns (C order), written in place
using Buffer = Array<double>;
using Values = Array<const double>;
using Indices = Array<const int64_t, 1>;
using Flags = Array<const int>;

namespace {

// The attribute names the kernel reads each tick, interned at import: PyObject_GetAttr with
// one of them skips the string a lookup by C string would make each time.
namespace names {
PyObject *q, *model, *data, *target, *feedforward, *com_ready;
}

// obj.name, obj.name = value (name: one of names::)
nb::object get(nb::handle obj, PyObject *name) {
  PyObject *value = PyObject_GetAttr(obj.ptr(), name);
  if (value == nullptr) throw nb::python_error();
  return nb::steal(value);
}

void set_attr(nb::handle obj, PyObject *name, PyObject *value) {
  if (PyObject_SetAttr(obj.ptr(), name, value) != 0) throw nb::python_error();
}

// The C++ object a Pinocchio object (pin.Model, pin.Data, pin.SE3) wraps, or null when obj
// is not one (one converter lookup: bp::extract's check() and its call would each make one).
template <class T>
T *wrapped_or_null(nb::handle obj) {
  return static_cast<T *>(
      bp::converter::get_lvalue_from_python(obj.ptr(), bp::converter::registered<T>::converters));
}

// ... or a TypeError
template <class T>
T &wrapped(nb::handle obj, const char *what) {
  T *p = wrapped_or_null<T>(obj);
  if (p == nullptr) throw nb::type_error((std::string("expected ") + what).c_str());
  return *p;
}

// A float64 numpy array of `size` values (a task's target), read without a copy when it is one.
Values values(nb::handle obj, size_t size, const char *what) {
  Values v = nb::cast<Values>(obj);
  if (v.size() != size) throw nb::value_error((std::string(what) + " has the wrong size").c_str());
  return v;
}

// Frame indices the model has, or a ValueError.
void check_frames(const Model &model, const std::vector<Eigen::Index> &frames) {
  for (Eigen::Index f : frames)
    if (f < 0 || f >= Eigen::Index(model.nframes))
      throw nb::value_error("frame index out of range");
}

// The velocity coordinates that move `joint` (those of the joints from the root to it),
// increasing; none for the universe.
std::vector<Eigen::Index> joint_columns(const Model &model, pinocchio::JointIndex joint) {
  std::vector<Eigen::Index> columns;
  if (joint == 0) return columns;
  for (pinocchio::JointIndex j : model.supports[joint])
    for (int i = 0; i < model.nvs[j]; ++i) columns.push_back(model.idx_vs[j] + i);
  std::sort(columns.begin(), columns.end());
  return columns;
}

// The kinematics pass of Configuration.update_kinematics: all joint Jacobians (with the
// forward kinematics), then the placements of `frames`, or of every frame when empty.
template <class Vector>
void kinematics_pass(const Model &model, Data &data, const Eigen::MatrixBase<Vector> &q,
                     const std::vector<Eigen::Index> &frames) {
  pinocchio::computeJointJacobians(model, data, q);
  if (frames.empty()) {
    pinocchio::updateFramePlacements(model, data);
  } else {
    for (Eigen::Index f : frames)
      pinocchio::updateFramePlacement(model, data, pinocchio::FrameIndex(f));
  }
}

// A new numpy array of this shape (uninitialised), and `out` pointing at its values to be
// filled. numpy.empty: ~0.1 us, where nanobind's export of a C++ buffer costs ~0.3 us.
template <class T = double>
nb::object new_array(std::initializer_list<size_t> shape, T *&out) {
  static_assert(std::is_same_v<T, double> || std::is_same_v<T, int64_t>);
  nb::object dims = nb::steal(PyTuple_New(Py_ssize_t(shape.size())));
  Py_ssize_t i = 0;
  for (size_t s : shape) PyTuple_SET_ITEM(dims.ptr(), i++, PyLong_FromSize_t(s));
  PyObject *args[] = {dims.ptr(), std::is_same_v<T, double> ? numpy_float64 : numpy_int64};
  nb::object array = nb::steal(PyObject_Vectorcall(numpy_empty, args, 2, nullptr));
  if (!array.is_valid()) throw nb::python_error();
  Py_buffer view;
  if (PyObject_GetBuffer(array.ptr(), &view, PyBUF_WRITABLE | PyBUF_C_CONTIGUOUS) != 0)
    throw nb::python_error();
  out = static_cast<T *>(view.buf);
  PyBuffer_Release(&view);
  return array;
}

nb::object new_vector(size_t n, double *&out) { return new_array({n}, out); }

// A bound at or beyond wbik's INF (wbik/qp.py) is no bound.
constexpr double NO_BOUND = 1e20;

// Seconds on a monotonic clock: the phases of a collision tick are timed with it (a few
// tens of ns a reading), for the benchmarks' cost split.
inline double now() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

// out = x clipped into [lb, ub]; false (out untouched) when x holds NaN or infinity.
bool clip_into(const double *x, const double *lb, const double *ub, double *out, size_t n) {
  for (size_t i = 0; i < n; ++i)
    if (!std::isfinite(x[i])) return false;
  for (size_t i = 0; i < n; ++i) out[i] = std::min(std::max(x[i], lb[i]), ub[i]);
  return true;
}

// daqp's C functions, resolved by bind_daqp in the daqp module Python has imported
DaqpQuadprog daqp_quadprog = nullptr;
DaqpDefaultSettings daqp_default_settings = nullptr;

// Resolve daqp's functions in its extension module at `path` (already loaded by `import
// daqp`: RTLD_NOLOAD never loads a second copy); whether they were found.
bool bind_daqp(const std::string &path) {
  void *module = dlopen(path.c_str(), RTLD_NOW | RTLD_NOLOAD);
  if (module == nullptr) return false;
  auto solve = reinterpret_cast<DaqpQuadprog>(dlsym(module, "daqp_quadprog"));
  auto defaults = reinterpret_cast<DaqpDefaultSettings>(dlsym(module, "daqp_default_settings"));
  if (solve == nullptr || defaults == nullptr) return false;
  daqp_quadprog = solve;
  daqp_default_settings = defaults;
  return true;
}

// A QP's minimiser guessed from the constraints active at the last step: the bounds
// (`active`: -1 at the lower bound, 1 at the upper, 0 free, one per coordinate) and, when
// given, the rows (`row_active`: 3 at the lower bound, 1 at the upper, 0 inactive, one per row
// of the k rows lower <= rows x <= upper, row-major k x n); some active. The bound coordinates
// at their bounds, the active rows held as equalities: the free coordinates from the Cholesky
// factor of their block of H (row-major n x n) and, with rows, the rows' multipliers from
// that of their Schur complement A_f H_ff^-1 A_f^T. Kept only when it meets the KKT
// conditions (every free coordinate inside its bounds, every other row holding, every
// active bound's and row's multiplier of the sign that holds it there): then it is the
// optimum of this strictly convex QP, the one daqp returns (to its round-off). Ticks move
// little, so the active set changes by a constraint or two: a factorisation or a few instead
// of daqp's iterations, one per constraint it activates. With rows (row_active given), a
// guess that fails is mended and tried again, up to MENDS times (MENDS_AFTER_GIVING_UP after
// a solve that gave up): the worst wrong-signed bound or row let go; else the worst
// violation taken, a coordinate outside its bounds put at that bound or a row that does not
// hold held. Without rows it is tried once: there daqp's warm start costs less than the
// factorisations mending takes (tried: mending made TALOS's box-only tick 1.3x slower, and
// its collision tick's QP 0.6 of what it was). With nothing active the guess is the
// unconstrained minimiser: tried on a box-only QP (one Cholesky factor, where daqp's set-up
// also inverts it: G1's tick 0.91 of its time, the arms' 0.94) and on a reduced QP
// (unconstrained_too: Daqp.reduce, whose rows daqp's set-up also multiplies; the hierarchy's
// levels 0.95), not on a QP with rows of its own (collision rows: the minimiser seldom holds
// them all, and TALOS's collision tick took 1.26x as long).
// row_lam (with row_active): the rows' multipliers as daqp gives them (> 0 at the upper
// bound, < 0 at the lower, 0 inactive), written when the guess holds.
struct ActiveSetGuess {
  bool solve(const double *Hp, const double *g, const double *lb, const double *ub,
             const int *active, Eigen::Index n, const double *rows, const double *lower,
             const double *upper, Eigen::Index k, double *xp, const int *row_active = nullptr,
             double *row_lam = nullptr, bool unconstrained_too = false) {
    bound_.assign(active, active + n);
    held_.assign(size_t(k), 0);
    factored_.clear();  // (a new H)
    if (row_active != nullptr) std::copy_n(row_active, k, held_.begin());
    const auto none = [](int a) { return a == 0; };
    if (k > 0 && !unconstrained_too && std::all_of(held_.begin(), held_.end(), none) &&
        std::all_of(active, active + n, none))
      return false;
    const bool with_rows = row_active != nullptr;
    const int mends = !with_rows ? 0 : gave_up ? MENDS_AFTER_GIVING_UP : MENDS;
    if (with_rows) gave_up = true;  // (until an attempt holds)
    for (int attempt = 0; attempt <= mends; ++attempt) {
      ++attempts;
      const int verdict = attempt_at(Hp, g, lb, ub, n, rows, lower, upper, k, xp);
      if (verdict < 0) return false;
      if (verdict == 0) {
        if (with_rows) gave_up = false;
        if (row_lam != nullptr) {
          std::fill(row_lam, row_lam + k, 0.0);
          for (size_t c = 0; c < rows_.size(); ++c) row_lam[rows_[c]] = -nu_[Eigen::Index(c)];
        }
        return true;
      }
    }
    return false;
  }

  bool gave_up = false;  // whether its last solve with rows found no active set (see MENDS)
  size_t attempts = 0;   // active sets tried so far

 private:
  // The minimiser with the bounds bound_ and the rows held_ active, into xp: 0 when it meets
  // the KKT conditions, 1 when it does not (bound_ or held_ mended for a next attempt), -1
  // when the guess gives up (a factorisation fails, nearly dependent or unbounded held rows,
  // a NaN).
  int attempt_at(const double *Hp, const double *g, const double *lb, const double *ub,
                 Eigen::Index n, const double *rows, const double *lower, const double *upper,
                 Eigen::Index k, double *xp) {
    const Eigen::Map<const RowMatrix> H(Hp, n, n);
    const Eigen::Map<const RowMatrix> A(rows, k, n);
    free_.clear();
    rows_.clear();
    for (Eigen::Index i = 0; i < n; ++i) {
      if (bound_[i] == 0) free_.push_back(i);
      xp[i] = bound_[i] < 0 ? lb[i] : bound_[i] > 0 ? ub[i] : 0.0;
      if (!std::isfinite(xp[i])) return -1;
    }
    for (Eigen::Index j = 0; j < k; ++j)
      if (held_[j] != 0) rows_.push_back(j);
    const Eigen::Index nf = Eigen::Index(free_.size()), nh = Eigen::Index(rows_.size());
    if (nh > nf) return -1;
    const Eigen::Map<Eigen::VectorXd> x(xp, n);
    nu_.setZero(nh);
    if (nf) {
      if (free_ != factored_) {  // (mending the rows alone keeps H's free block)
        L_ = H(free_, free_);
        // (Eigen's LLT::compute works in blocks of 8 from 32 rows on: at a humanoid's ~40
        // coordinates its unblocked loop takes half the time)
        if (Eigen::internal::llt_inplace<double, Eigen::Lower>::unblocked(L_) >= 0) return -1;
        factored_ = free_;
      }
      rhs_.resize(nf);
      for (Eigen::Index a = 0; a < nf; ++a) rhs_[a] = -(g[free_[a]] + H.row(free_[a]).dot(x));
      const auto L = L_.triangularView<Eigen::Lower>();
      L.solveInPlace(rhs_);  // the free coordinates' minimiser, the rows aside
      L.adjoint().solveInPlace(rhs_);
      if (nh) {  // x_f += H_ff^-1 A_f^T nu, A_f x_f = b - A_fixed x_fixed
        Y_ = A(rows_, free_).transpose();
        L.solveInPlace(Y_);  // L^-1 A_f^T
        schur_.compute(Y_.transpose() * Y_);
        if (schur_.info() != Eigen::Success) return -1;
        const auto d = schur_.matrixLLT().diagonal().cwiseAbs();
        if (!(d.minCoeff() > ROW_CONDITION * d.maxCoeff())) return -1;
        for (Eigen::Index c = 0; c < nh; ++c) {
          const Eigen::Index j = rows_[c];
          const double bound = held_[j] == 3 ? lower[j] : upper[j];
          if (!(std::abs(bound) < NO_BOUND)) return -1;
          double at = 0.0;
          for (Eigen::Index a = 0; a < nf; ++a) at += A(j, free_[a]) * rhs_[a];
          nu_[c] = bound - A.row(j).dot(x) - at;  // (x: zero on the free coordinates)
        }
        schur_.solveInPlace(nu_);
        step_.noalias() = Y_ * nu_;
        L.adjoint().solveInPlace(step_);
        rhs_ += step_;
      }
      for (Eigen::Index a = 0; a < nf; ++a) xp[free_[a]] = rhs_[a];
    }
    if (!x.allFinite()) return -1;
    // the dual conditions: a held row's multiplier, a bound's gradient pushing outwards
    // (a lower bound pushes up: nu >= 0, gradient >= 0)
    double worst = 0.0;
    Eigen::Index let_go_row = -1, let_go_bound = -1;
    for (Eigen::Index c = 0; c < nh; ++c) {
      const double wrong = held_[rows_[c]] == 3 ? -nu_[c] : nu_[c];
      if (!(wrong <= 0.0) && !(wrong <= worst)) worst = wrong, let_go_row = c;
    }
    for (Eigen::Index i = 0; i < n; ++i) {
      if (bound_[i] == 0) continue;
      double gradient = H.row(i).dot(x) + g[i];
      for (Eigen::Index c = 0; c < nh; ++c) gradient -= A(rows_[c], i) * nu_[c];
      const double wrong = bound_[i] < 0 ? -gradient : gradient;
      if (!(wrong <= 0.0) && !(wrong <= worst)) worst = wrong, let_go_bound = i, let_go_row = -1;
    }
    if (let_go_bound >= 0) {
      bound_[let_go_bound] = 0;
      return 1;
    }
    if (let_go_row >= 0) {
      held_[rows_[let_go_row]] = 0;
      return 1;
    }
    // the primal conditions: free coordinates inside their bounds, the other rows holding
    Eigen::Index fix = -1, hold = -1;
    worst = 0.0;
    for (Eigen::Index a = 0; a < nf; ++a) {
      const Eigen::Index i = free_[a];
      if (x[i] >= lb[i] && x[i] <= ub[i]) continue;
      const double out = x[i] < lb[i] ? lb[i] - x[i] : x[i] - ub[i];
      if (!(out > 0.0)) return -1;  // (a NaN bound)
      if (out > worst) worst = out, fix = i;
    }
    if (k) {
      r_.noalias() = A * x;
      for (Eigen::Index j = 0; j < k; ++j) {
        if (held_[j] != 0 || (r_[j] >= lower[j] && r_[j] <= upper[j])) continue;
        const double out = r_[j] < lower[j] ? lower[j] - r_[j] : r_[j] - upper[j];
        if (!(out > 0.0)) return -1;  // (a NaN bound)
        if (out > worst) worst = out, hold = j, fix = -1;
      }
    }
    if (fix >= 0) {
      bound_[fix] = x[fix] < lb[fix] ? -1 : 1;
      return 1;
    }
    if (hold >= 0) {
      held_[hold] = r_[hold] < lower[hold] ? 3 : 1;
      return 1;
    }
    return 0;
  }

  // the guess is mended this many times at most before daqp takes the tick, and after a
  // tick where it gave up not at all: such ticks come in runs (a collision whose active set
  // changes tick after tick), where a failed guess costs its 9 factorisations and daqp
  // still takes the tick (TALOS's hands driven through each other: the guess gave up on a
  // quarter of its ticks; tried once there, the tick's mean time 0.89 and its 90th
  // percentile 0.74 of what they were, its median the same)
  static constexpr int MENDS = 8, MENDS_AFTER_GIVING_UP = 0;
  // the held rows' Schur complement is refused below this conditioning (its Cholesky
  // diagonal's smallest over largest): nearly dependent rows are left to daqp
  static constexpr double ROW_CONDITION = 1e-6;
  std::vector<int> bound_, held_;  // the attempt's active bounds and rows
  std::vector<Eigen::Index> free_, rows_, factored_;  // its free coordinates, held rows; L_'s
  Eigen::MatrixXd Y_;
  Eigen::VectorXd rhs_, nu_, r_, step_;
  Eigen::MatrixXd L_;  // the Cholesky factor of H's free block (its lower triangle)
  Eigen::LLT<Eigen::MatrixXd> schur_;
};

// A QP's H as A^T A + diag(d): A row-major, rows x n (a hierarchy level's rows and diagonal)
struct Factors {
  const double *A;
  Eigen::Index rows;
  const double *d;
};

// daqp's solve with fixed settings (daqp's defaults but primal_tol and eps_prox), called as
// daqp.solve is: minimise 1/2 x'Hx + g'x subject to lower <= [x[:ms]; A x] <= upper, where
// ms = len(upper) - rows of A are simple bounds and sense 5 marks an equality.
class Daqp {
 public:
  Daqp(double primal_tol, double eps_prox) {
    if (daqp_quadprog == nullptr) throw std::runtime_error("daqp's C functions are not bound");
    daqp_default_settings(&settings_);
    settings_.primal_tol = primal_tol;
    settings_.eps_prox = eps_prox;
  }

  // x as a new array, or None unless daqp's exitflag > 0.
  nb::object operator()(Values H, Values g, Values A, Values upper, Values lower, Flags sense) {
    const size_t n = g.size(), m = upper.size();
    const size_t rows = A.ndim() == 2 ? A.shape(0) : 0;
    if (H.size() != n * n || A.ndim() != 2 || (rows && A.shape(1) != n) || lower.size() != m ||
        sense.size() != m || rows > m || m - rows > n)
      throw nb::value_error("daqp: arrays of inconsistent shapes");
    double *x;
    nb::object out = new_vector(n, x);
    const int flag = solve(H.data(), g.data(), rows ? A.data() : nullptr, upper.data(),
                           lower.data(), sense.data(), int(n), int(m), int(m - rows), x);
    return flag > 0 ? out : nb::none();
  }

  // x minimising 1/2 x'Hx + g'x under lb <= x <= ub, l <= C x <= u and E x = f with the
  // equality rows eliminated (wbik/solvers/nullspace.py gives the formulas, which this
  // mirrors), as a new array; None when the elimination does not apply or the reduced QP
  // fails. C may have no rows.
  nb::object reduced(Values H, Values g, Values lb, Values ub, Values C, Values l, Values u,
                     Values E, Values f, double rank_tolerance) {
    const Eigen::Index n = g.size(), m = E.ndim() == 2 ? E.shape(0) : 0;
    const Eigen::Index mc = C.ndim() == 2 ? C.shape(0) : 0;
    if (H.size() != size_t(n * n) || E.ndim() != 2 || (m && E.shape(1) != size_t(n)) ||
        C.ndim() != 2 || (mc && C.shape(1) != size_t(n)) || lb.size() != size_t(n) ||
        ub.size() != size_t(n) || l.size() != size_t(mc) || u.size() != size_t(mc) ||
        f.size() != size_t(m))
      throw nb::value_error("daqp reduced: arrays of inconsistent shapes");
    double *x;
    nb::object out = new_vector(n, x);
    return reduce(H.data(), g.data(), lb.data(), ub.data(), C.data(), mc, l.data(), u.data(),
                  E.data(), m, f.data(), n, rank_tolerance, x) > 0 ? out : nb::none();
  }

  static constexpr int NOT_REDUCED = -1000;  // reduce's flag: the elimination does not apply
  static constexpr double FREE_PIVOT = 0.1;  // reduce's pivoting threshold (see there)

  // reduced's work on raw arrays (row-major C: mc x n, E: m x n): daqp's exitflag on the
  // reduced QP (> 0: x written), or NOT_REDUCED.
  //
  // active, guess: the bounds active at the last step (per coordinate) and an ActiveSetGuess,
  // which first tries them on the reduced QP (its rows all inactive; `guessed` says whether it
  // held).
  // warm: solve_rows' (its n bounds, then the mc rows of C), daqp's start on the reduced QP.
  // diagonal_H: H is diagonal (a level of diagonal tasks alone).
  // factors: H's factors A^T A + diag(d) (a hierarchy level's rows), through which the reduced
  // H is formed when that takes fewer products (a level of few rows: a hand level's 12).
  int reduce(const double *H, const double *g, const double *lbv, const double *ubv,
             const double *C, Eigen::Index mc, const double *lv, const double *uv,
             const double *E, Eigen::Index m, const double *f, Eigen::Index n,
             double rank_tolerance, double *x, const int *active = nullptr,
             ActiveSetGuess *guess = nullptr, bool *guessed = nullptr, const int *warm = nullptr,
             bool diagonal_H = false, const Factors *factors = nullptr) {
    Eigen::Map<const RowMatrix> Hm(H, n, n), Em(E, m, n), Cm(C, mc, n);
    S_.clear();
    F_.clear();
    for (Eigen::Index j = 0; j < n; ++j) ((Em.col(j).array() != 0.0).any() ? S_ : F_).push_back(j);
    const Eigen::Index s = S_.size(), nf = F_.size(), k = s - m;
    if (k <= 0) return NOT_REDUCED;
    // P E_S^T = [L_1; L_2] U, Gaussian elimination with partial pivoting in place (as
    // LAPACK's getrf); the pivots reorder S, the basic coordinates first. A pivot on a
    // coordinate the last step held at a bound gives way to the largest on a free one within
    // FREE_PIVOT of it (the growth of the factors stays bounded): the bounds then stay on the
    // reduced QP's own coordinates, where the active-set guess holds them (it takes every row
    // inactive), and the reduced QP is the same (TALOS's posture level: the guess decides
    // 2003 of 2050 ticks against 991).
    lu_ = Em(Eigen::all, S_).transpose();
    for (Eigen::Index j = 0; j < m; ++j) {
      Eigen::Index pivot;
      const double largest = lu_.col(j).tail(s - j).cwiseAbs().maxCoeff(&pivot);
      if (active != nullptr && active[S_[j + pivot]] != 0) {
        double best = -1.0;
        Eigen::Index at = -1;
        for (Eigen::Index i = j; i < s; ++i)
          if (active[S_[i]] == 0 && std::abs(lu_(i, j)) > best)
            best = std::abs(lu_(i, j)), at = i - j;
        if (at >= 0 && best >= FREE_PIVOT * largest) pivot = at;
      }
      if (pivot > 0) {
        lu_.row(j).swap(lu_.row(j + pivot));
        std::swap(S_[j], S_[j + pivot]);
      }
      if (lu_(j, j) == 0.0) return NOT_REDUCED;
      lu_.col(j).tail(s - j - 1) /= lu_(j, j);
      lu_.bottomRightCorner(s - j - 1, m - j - 1).noalias() -=
          lu_.col(j).tail(s - j - 1) * lu_.row(j).tail(m - j - 1);
    }
    const auto diagonal = lu_.diagonal().cwiseAbs();
    if (!(diagonal.minCoeff() > rank_tolerance * diagonal.maxCoeff())) return NOT_REDUCED;
    const auto L1T = lu_.topRows(m).triangularView<Eigen::UnitLower>().transpose();
    Eigen::VectorXd &x0 = x0_;
    x0 = lu_.topRows(m).triangularView<Eigen::Upper>().transpose().solve(
        Eigen::Map<const Eigen::VectorXd>(f, m));
    L1T.solveInPlace(x0);
    // x_B = x_0 + W x_N, i.e. x_S = [x_0; 0] + Z x_N with Z = [W; I]: each product with Z
    // below is one with W plus the identity's columns (less than half the flops on TALOS's
    // levels, s = 38, m = 15 or 27)
    W_ = -lu_.bottomRows(k).transpose();
    L1T.solveInPlace(W_);
    C_S_ = Cm(Eigen::all, S_);
    const Eigen::Index nr = nf + k, rows = m + mc;
    Hr_.resize(nr, nr);
    Eigen::VectorXd &gr = gr_, &gS = gS_;
    gr.resize(nr);
    gS.resize(s);
    for (Eigen::Index i = 0; i < s; ++i) gS[i] = g[S_[i]];
    for (Eigen::Index i = 0; i < nf; ++i) gr[i] = g[F_[i]];
    if (diagonal_H) {  // (a posture level's: the products with H are scalings)
      d_S_.resize(s);
      for (Eigen::Index i = 0; i < s; ++i) d_S_[i] = Hm(S_[i], S_[i]);
      Hr_.setZero();
      for (Eigen::Index i = 0; i < nf; ++i) Hr_(i, i) = Hm(F_[i], F_[i]);
      HZ_.noalias() = d_S_.head(m).asDiagonal() * W_;  // H_BB W
      Hr_.bottomRightCorner(k, k).noalias() = W_.transpose() * HZ_;
      Hr_.bottomRightCorner(k, k).diagonal() += d_S_.tail(k);
      gS.head(m) += d_S_.head(m).cwiseProduct(x0);
    } else if (factors != nullptr && factors->rows * (m + k) < m * (s + k)) {
      // Z^T (A^T A + D) Z = (A Z)^T (A Z) + Z^T D Z, and H x_0 = A^T (A x_0) + D x_0: the
      // products on the level's few rows rather than on H's s columns
      const Eigen::Map<const RowMatrix> Af(factors->A, factors->rows, n);
      const Eigen::Map<const Eigen::VectorXd> d(factors->d, n);
      A_S_ = Af(Eigen::all, S_);
      P_.noalias() = A_S_.leftCols(m) * W_;  // A_S Z
      P_ += A_S_.rightCols(k);
      d_S_.resize(s);
      for (Eigen::Index i = 0; i < s; ++i) d_S_[i] = d[S_[i]];
      Hr_.topLeftCorner(nf, nf) = Hm(F_, F_);
      Hr_.bottomRightCorner(k, k).noalias() = P_.transpose() * P_;
      if ((d_S_.head(m).array() != 0.0).any()) {
        HZ_.noalias() = d_S_.head(m).asDiagonal() * W_;  // D_B W
        Hr_.bottomRightCorner(k, k).noalias() += W_.transpose() * HZ_;
      }
      Hr_.bottomRightCorner(k, k).diagonal() += d_S_.tail(k);
      Ax0_.noalias() = A_S_.leftCols(m) * x0;
      gS.noalias() += A_S_.transpose() * Ax0_;
      gS.head(m) += d_S_.head(m).cwiseProduct(x0);
      if (nf) {
        A_F_ = Af(Eigen::all, F_);
        Hr_.topRightCorner(nf, k).noalias() = A_F_.transpose() * P_;
        Hr_.bottomLeftCorner(k, nf) = Hr_.topRightCorner(nf, k).transpose();
        gr.head(nf).noalias() += A_F_.transpose() * Ax0_;
      }
    } else {
      H_SS_ = Hm(S_, S_);
      H_FS_ = Hm(F_, S_);
      HZ_.noalias() = H_SS_.leftCols(m) * W_;  // H_SS Z
      HZ_ += H_SS_.rightCols(k);
      Hr_.topLeftCorner(nf, nf) = Hm(F_, F_);
      Hr_.topRightCorner(nf, k).noalias() = H_FS_.leftCols(m) * W_;
      Hr_.topRightCorner(nf, k) += H_FS_.rightCols(k);
      Hr_.bottomLeftCorner(k, nf) = Hr_.topRightCorner(nf, k).transpose();
      Hr_.bottomRightCorner(k, k).noalias() = W_.transpose() * HZ_.topRows(m);
      Hr_.bottomRightCorner(k, k) += HZ_.bottomRows(k);
      gr.head(nf).noalias() += H_FS_.leftCols(m) * x0;
      gS.noalias() += H_SS_.leftCols(m) * x0;
    }
    gr.tail(k) = gS.tail(k);
    gr.tail(k).noalias() += W_.transpose() * gS.head(m);
    A_.setZero(rows, nr);
    A_.block(0, nf, m, k) = W_;
    A_.block(m, 0, mc, nf) = Cm(Eigen::all, F_);
    A_.block(m, nf, mc, k) = C_S_.rightCols(k);
    A_.block(m, nf, mc, k).noalias() += C_S_.leftCols(m) * W_;
    Eigen::VectorXd &Cx0 = Cx0_;
    Cx0.noalias() = C_S_.leftCols(m) * x0;
    upper_.resize(nr + rows);
    lower_.resize(nr + rows);
    for (Eigen::Index i = 0; i < nf; ++i) {
      upper_[i] = ubv[F_[i]];
      lower_[i] = lbv[F_[i]];
    }
    for (Eigen::Index i = 0; i < k; ++i) {
      upper_[nf + i] = ubv[S_[m + i]];
      lower_[nf + i] = lbv[S_[m + i]];
    }
    for (Eigen::Index i = 0; i < m; ++i) {
      upper_[nr + i] = ubv[S_[i]] - x0[i];
      lower_[nr + i] = lbv[S_[i]] - x0[i];
    }
    for (Eigen::Index i = 0; i < mc; ++i) {
      upper_[nr + m + i] = uv[i] - Cx0[i];
      lower_[nr + m + i] = lv[i] - Cx0[i];
    }
    sense_.assign(nr + rows, 0);
    if (warm != nullptr) {  // (see solve_rows) on the reduced QP's constraints
      for (Eigen::Index i = 0; i < nf; ++i) sense_[i] = warm[F_[i]];
      for (Eigen::Index i = 0; i < k; ++i) sense_[nf + i] = warm[S_[m + i]];
      for (Eigen::Index i = 0; i < m; ++i) sense_[nr + i] = warm[S_[i]];
      for (Eigen::Index i = 0; i < mc; ++i) sense_[nr + m + i] = warm[n + i];
    }
    z_.resize(nr);
    int flag = 0;
    rows_lam_ = -1;  // (a guess that holds has every row inactive)
    if (guess) {  // the last step's active bounds, on the reduced coordinates
      active_.resize(nr);
      for (Eigen::Index i = 0; i < nf; ++i) active_[i] = active[F_[i]];
      for (Eigen::Index i = 0; i < k; ++i) active_[nf + i] = active[S_[m + i]];
      *guessed = guess->solve(Hr_.data(), gr.data(), lower_.data(), upper_.data(),
                              active_.data(), nr, A_.data(), lower_.data() + nr,
                              upper_.data() + nr, rows, z_.data(), nullptr, nullptr, true);
      if (*guessed) flag = 1;
    }
    if (flag == 0) {
      flag = solve(Hr_.data(), gr.data(), rows ? A_.data() : nullptr, upper_.data(),
                   lower_.data(), sense_.data(), int(nr), int(nr + rows), int(nr), z_.data());
      rows_lam_ = nr + m;
    }
    if (flag <= 0) return flag;
    for (Eigen::Index i = 0; i < nf; ++i) x[F_[i]] = z_[i];
    for (Eigen::Index i = 0; i < k; ++i) x[S_[m + i]] = z_[nf + i];
    x0.noalias() += W_ * z_.tail(k);
    for (Eigen::Index i = 0; i < m; ++i) x[S_[i]] = x0[i];
    return flag;
  }

  // x minimising 1/2 x'Hx + g'x under lb <= x <= ub and lower <= rows x <= upper (row-major,
  // m x n; the first mi rows inequalities, the others equalities, lower = upper) as
  // DaqpBackend.solve_stacked solves it: the equalities eliminated first (reduce), else
  // (dependent rows, a failed reduced QP) all rows to daqp, the equalities of sense 5.
  // daqp's exitflag (> 0: x written).
  // active, guess, guessed: as reduce takes them.
  // warm: daqp's starting working set for the whole QP (n + m senses: 1 at the upper bound, 3
  // at the lower, else 0; the equalities' are left out), or none. daqp's dual active-set
  // method adds them first and drops the ones the optimum does not hold: the same optimum
  // (to round-off), in an iteration where the working set is right instead of one per
  // constraint it activates. After a solve, rows_lam() holds the multipliers of the mi
  // inequality rows (> 0 active at the upper bound, < 0 at the lower), or is null when none
  // is active (the guess decided).
  int solve_rows(const double *H, const double *g, const double *lb, const double *ub,
                 const double *rows, const double *lower, const double *upper, size_t n,
                 size_t m, size_t mi, double rank_tolerance, double *x,
                 const int *active = nullptr, ActiveSetGuess *guess = nullptr,
                 bool *guessed = nullptr, const int *warm = nullptr) {
    int flag = NOT_REDUCED;
    if (m > mi)
      flag = reduce(H, g, lb, ub, rows, Eigen::Index(mi), lower, upper, rows + mi * n,
                    Eigen::Index(m - mi), lower + mi, Eigen::Index(n), rank_tolerance, x,
                    active, guess, guessed, warm);
    if (flag > 0) return flag;
    bounds_upper_.resize(n + m);  // the box as simple bounds, then the rows
    bounds_lower_.resize(n + m);
    std::copy_n(ub, n, bounds_upper_.begin());
    std::copy_n(upper, m, bounds_upper_.begin() + n);
    std::copy_n(lb, n, bounds_lower_.begin());
    std::copy_n(lower, m, bounds_lower_.begin() + n);
    if (warm != nullptr)
      rows_sense_.assign(warm, warm + n + m);
    else
      rows_sense_.assign(n + m, 0);
    std::fill(rows_sense_.begin() + n + mi, rows_sense_.end(), 5);
    flag = solve(H, g, m ? rows : nullptr, bounds_upper_.data(), bounds_lower_.data(),
                 rows_sense_.data(), int(n), int(n + m), int(n), x);
    rows_lam_ = Eigen::Index(n);
    return flag;
  }

  const double *rows_lam() const { return rows_lam_ < 0 ? nullptr : lam_.data() + rows_lam_; }
  size_t iterations() const { return iterations_; }  // daqp's, over every solve so far

  // daqp's exitflag (> 0: solved, x written).
  int solve(const double *H, const double *g, const double *A, const double *upper,
            const double *lower, const int *sense, int n, int m, int ms, double *x) {
    lam_.resize(std::max(m, 1));
    DAQPProblem problem{n, m, ms, const_cast<double *>(H), const_cast<double *>(g),
                        const_cast<double *>(A), const_cast<double *>(upper),
                        const_cast<double *>(lower), const_cast<int *>(sense), nullptr, 0, 0};
    DAQPResult result{};
    result.x = x;
    result.lam = lam_.data();
    daqp_quadprog(&result, &problem, &settings_);
    iterations_ += size_t(std::max(result.iter, 0));
    return result.exitflag;
  }

 private:
  DAQPSettings settings_;
  std::vector<double> lam_;  // the multipliers of the last solve
  Eigen::Index rows_lam_ = -1;  // (see solve_rows) where in lam_, or -1
  size_t iterations_ = 0;
  // reduced's work: the involved and free coordinates, the LU, the reduced problem
  std::vector<Eigen::Index> S_, F_;
  Eigen::MatrixXd lu_, W_, H_SS_, H_FS_, C_S_, HZ_, A_S_, A_F_, P_;
  RowMatrix Hr_, A_;
  Eigen::VectorXd upper_, lower_, z_, x0_, gr_, gS_, Cx0_, d_S_, Ax0_;
  std::vector<int> sense_, active_;
  std::vector<double> bounds_upper_, bounds_lower_;  // solve_rows': the box and the rows
  std::vector<int> rows_sense_;
  friend class Hierarchy;  // (its levels' copies add their iterations to the one it is given)
};

// A contact's residual to its held pose and its Jacobian (Contact.residual): a surface
// contact e = log6(T*^-1 T_F) and J = Jlog6 J_F^local (J_F^local alone once |e| is below
// jlog_identity, where Jlog6 = I to round-off); a point contact e = p_F - p* and J its world
// Jacobian. Writes e (dim values) and J (dim x nv); J6 is scratch (6 x nv).
void contact_error(const Model &model, Data &data, pinocchio::FrameIndex f,
                   const pinocchio::SE3 &target, bool surface, double jlog_identity,
                   double *J, double *out, Data::Matrix6x &J6) {
  const Eigen::Index dim = surface ? 6 : 3;
  Eigen::Map<Eigen::VectorXd> e(out, dim);
  RowMap Jm(J, dim, model.nv);
  J6.setZero();  // (getFrameJacobian leaves the columns off the frame's chain as they are)
  if (surface) {
    const pinocchio::SE3 error = target.actInv(data.oMf[f]);
    e = pinocchio::log6(error).toVector();
    pinocchio::getFrameJacobian(model, data, f, pinocchio::LOCAL, J6);
    if (e.cwiseAbs().maxCoeff() < jlog_identity) {
      Jm = J6;
    } else {
      Eigen::Matrix<double, 6, 6> Jlog;
      pinocchio::Jlog6(error, Jlog);
      Jm.noalias() = Jlog * J6;
    }
  } else {
    e = data.oMf[f].translation() - target.translation();
    pinocchio::getFrameJacobian(model, data, f, pinocchio::LOCAL_WORLD_ALIGNED, J6);
    Jm = J6.topRows<3>();
  }
}

void contact_error(nb::handle conf, Eigen::Index frame, nb::handle pose, bool surface,
                   double jlog_identity, Buffer J, double *out) {
  const Model &model = wrapped<Model>(get(conf, names::model), "a pin.Model");
  Data &data = wrapped<Data>(get(conf, names::data), "a pin.Data");
  const auto &target = wrapped<pinocchio::SE3>(pose, "an SE3 pose");
  const size_t dim = surface ? 6 : 3;
  if (frame < 0 || frame >= Eigen::Index(model.nframes) || J.ndim() != 2 ||
      J.shape(0) != dim || J.shape(1) != size_t(model.nv))
    throw nb::value_error("contact_residual: frame or J of the wrong shape");
  Data::Matrix6x J6(6, model.nv);
  contact_error(model, data, pinocchio::FrameIndex(frame), target, surface, jlog_identity,
                J.data(), out, J6);
}

// f = -e, less the drift e - predicted when a prediction is held and every |drift| is below
// drift_cap; predicted becomes e + f (what the rows predict for the next tick).
void contact_target(const double *e, double *predicted, bool has_predicted, double drift_cap,
                    size_t dim, double *f) {
  bool cancel = has_predicted;  // (NaN is not below the cap)
  for (size_t i = 0; cancel && i < dim; ++i) cancel = std::abs(e[i] - predicted[i]) < drift_cap;
  for (size_t i = 0; i < dim; ++i) {
    f[i] = -e[i];
    if (cancel) f[i] -= e[i] - predicted[i];
    predicted[i] = e[i] + f[i];
  }
}

// The support polygon's rows = N J_com,xy and upper = scale (bound - N c_xy) (N: the edges'
// normals, k x 2), from the CoM and its Jacobian that data holds.
void write_polygon_rows(const Data &data, const double *normals, const double *bound, Eigen::Index k,
                  double scale, double *rows, double *upper) {
  Eigen::Map<const RowMatrix> N(normals, k, 2);
  RowMap(rows, k, data.Jcom.cols()).noalias() = N * data.Jcom.topRows<2>();
  Eigen::Map<Eigen::VectorXd>(upper, k) =
      scale * (Eigen::Map<const Eigen::VectorXd>(bound, k) - N * data.com[0].head<2>());
}

// The largest |log6| (surface) or |p - p*| (point) coordinate of the frames off their poses
// at q (+) dq, from a forward kinematics pass into data (a scratch Data).
double step_end_worst(const Model &model, Data &data, const double *q, const double *dq,
                      const std::vector<Eigen::Index> &frames,
                      const std::vector<const pinocchio::SE3 *> &poses,
                      const std::vector<int> &surface) {
  Eigen::VectorXd q_end(model.nq);
  pinocchio::integrate(model, Eigen::Map<const Eigen::VectorXd>(q, model.nq),
                       Eigen::Map<const Eigen::VectorXd>(dq, model.nv), q_end);
  pinocchio::forwardKinematics(model, data, q_end);
  double worst = 0.0;
  for (size_t i = 0; i < frames.size(); ++i) {
    const pinocchio::SE3 &placement =
        pinocchio::updateFramePlacement(model, data, pinocchio::FrameIndex(frames[i]));
    const double off =
        surface[i] ? pinocchio::log6(poses[i]->actInv(placement)).toVector().cwiseAbs().maxCoeff()
                   : (placement.translation() - poses[i]->translation()).cwiseAbs().maxCoeff();
    worst = std::max(worst, off);
  }
  return worst;
}

enum class Kind { Python, Pose, Position, Orientation, Com };

// A dense task's rows of A and b. The kernel writes them itself for a compiled kind (else
// the task's Python compute has), scales them and adds their share of H and g over the
// columns their Jacobian can touch: the velocity coordinates of the joints that carry the
// frame (all of them for the CoM and for Python tasks). A foot's 6 rows of TALOS touch 12
// of its 38 columns: its share of H costs a tenth of a dense product.
struct Block {
  nb::object task;  // read each build: its target, its feedforward
  Eigen::Index row, dim;
  Eigen::VectorXd ff_scale;  // sqrt(weight) (1 - gain)
  bool compiled;
  Kind kind;
  Eigen::Index frame;
  Eigen::Vector3d offset;        // Position: the point in the frame's axes
  std::vector<int> axes;         // Com: the world axes kept
  std::vector<Eigen::Index> support;  // increasing; empty: every column
  Eigen::MatrixXd M, MtM;        // scratch: the rows on the support, and their product
};

struct Diagonal {  // a task whose Jacobian selects velocity coordinates (posture, damping)
  bool posture;      // e = (q (-) q*)[selection]; else e = 0 (damping)
  nb::object task;   // read each build: its target q*, its feedforward
  Buffer e;          // the Stack's residual buffer (read by its reports)
  std::vector<Eigen::Index> selection;
  Eigen::VectorXd scale, ff_scale;  // weight gain, weight (1 - gain)
};

struct PositionLimit {  // lower - q <= dq <= upper - q on the limited joints, inside the rates
  std::vector<Eigen::Index> v, q;
  Eigen::VectorXd lower, upper;
};

// The residual and Jacobian rows of the compiled tasks, raw (e, J), into A and b (numpy
// buffers of the caller): what converged IK evaluates at each iterate, and what a Stack's
// build starts from.
class TaskRows {
 public:
  // frames: those whose placements evaluate() updates (all when empty)
  TaskRows(nb::object model, Buffer A, Buffer b, std::vector<Eigen::Index> frames = {})
      : model_obj_(model), model_(&wrapped<Model>(model, "a pin.Model")), A_buf_(A), b_buf_(b),
        m_(A.ndim() == 2 ? A.shape(0) : 0), nv_(model_->nv), frames_(std::move(frames)),
        J6_(6, model_->nv) {
    if (A.ndim() != 2 || A.shape(1) != size_t(nv_) || b.size() != size_t(m_))
      throw nb::value_error("TaskRows: buffers of inconsistent shapes");
    check_frames(*model_, frames_);
  }

  // A dense task at rows [row, row + dim): kind "pose", "position", "orientation", "com",
  // or "" when its Python compute writes the raw rows before each build.
  void add_task(nb::object task, Eigen::Index row, Values ff_scale, const std::string &kind,
                Eigen::Index frame, Values offset, std::vector<int> axes) {
    Block k{task, row, Eigen::Index(ff_scale.size()),
            Eigen::Map<const Eigen::VectorXd>(ff_scale.data(), ff_scale.size()), true,
            Kind::Python, frame, Eigen::Vector3d::Zero(), axes, {}, {}, {}};
    Eigen::Index dim = k.dim;
    if (kind.empty()) k.compiled = false;
    else if (kind == "pose") k.kind = Kind::Pose, dim = 6;
    else if (kind == "position") k.kind = Kind::Position, dim = 3;
    else if (kind == "orientation") k.kind = Kind::Orientation, dim = 3;
    else if (kind == "com") k.kind = Kind::Com, dim = Eigen::Index(axes.size());
    else throw nb::value_error(("unknown compiled task kind " + kind).c_str());
    if (dim != k.dim) throw nb::value_error("a task's feed-forward scale has the wrong size");
    if (row < 0 || row + dim > m_) throw nb::value_error("task rows out of range");
    for (int a : axes)
      if (a < 0 || a > 2) throw nb::value_error("CoM axes are 0, 1, 2");
    if (offset.size() == 3) k.offset = Eigen::Map<const Eigen::Vector3d>(offset.data());
    if (k.kind == Kind::Pose || k.kind == Kind::Position || k.kind == Kind::Orientation) {
      if (frame < 0 || frame >= Eigen::Index(model_->nframes))
        throw nb::value_error("frame index out of range");
      k.support = joint_columns(*model_, model_->frames[frame].parentJoint);
      k.M.resize(dim, Eigen::Index(k.support.size()));
      k.MtM.resize(Eigen::Index(k.support.size()), Eigen::Index(k.support.size()));
    }
    blocks_.push_back(std::move(k));
  }

  // The kinematics pass at conf.q and the raw rows of the compiled tasks: one iterate of
  // converged IK.
  void evaluate(nb::handle conf) {
    Data &data = use(conf);
    Values q = values(get(conf, names::q), size_t(model_->nq), "q");
    kinematics_pass(*model_, data, Eigen::Map<const Eigen::VectorXd>(q.data(), model_->nq),
                    frames_);
    RowMap A(A_buf_.data(), m_, nv_);
    VectorMap b(b_buf_.data(), m_);
    for (Block &k : blocks_)
      if (k.compiled) write_rows(k, conf, data, A, b);
  }

 protected:
  // conf's own model (the tasks' robot may be another one loaded alike) and data
  Data &use(nb::handle conf) {
    nb::object model = get(conf, names::model);
    if (!model.is(model_obj_)) {
      const Model &other = wrapped<Model>(model, "a pin.Model");
      if (other.nv != model_->nv || other.nq != model_->nq || other.nframes != model_->nframes)
        throw nb::value_error("the configuration's model differs from the tasks' one");
      model_obj_ = model;
      model_ = &other;
    }
    return wrapped<Data>(get(conf, names::data), "a pin.Data");
  }

  void write_rows(const Block &c, nb::handle conf, Data &data, RowMap &A, VectorMap &b) {
    switch (c.kind) {
      case Kind::Pose: {  // e = log6(T*^-1 T_F), J = Jlog6 J_F^local
        const auto &target = wrapped<pinocchio::SE3>(get(c.task, names::target), "an SE3 target");
        const pinocchio::SE3 error = target.actInv(data.oMf[c.frame]);
        b.segment<6>(c.row) = pinocchio::log6(error).toVector();
        pinocchio::Jlog6(error, Jlog6_);
        frame_jacobian(c.frame, data, pinocchio::LOCAL);
        for (Eigen::Index j : c.support)  // (the other columns are zero, and stay so)
          A.col(j).segment<6>(c.row).noalias() = Jlog6_ * J6_.col(j);
        break;
      }
      case Kind::Orientation: {  // e = log3(R*^T R_F), J = Jlog3 J_F^local[3:]
        Values t = values(get(c.task, names::target), 9, "a rotation target");
        const Eigen::Matrix3d error =
            Eigen::Map<const Rotation>(t.data()).transpose() * data.oMf[c.frame].rotation();
        b.segment<3>(c.row) = pinocchio::log3(error);
        Eigen::Matrix3d Jlog3;
        pinocchio::Jlog3(error, Jlog3);
        frame_jacobian(c.frame, data, pinocchio::LOCAL);
        for (Eigen::Index j : c.support)
          A.col(j).segment<3>(c.row).noalias() = Jlog3 * J6_.col(j).tail<3>();
        break;
      }
      case Kind::Position: {  // e = p + R v - p*, J = J_lin - [R v]_x J_ang (world axes)
        Values t = values(get(c.task, names::target), 3, "a position target");
        const pinocchio::SE3 &pose = data.oMf[c.frame];
        const Eigen::Vector3d lever = pose.rotation() * c.offset;
        b.segment<3>(c.row) =
            pose.translation() + lever - Eigen::Map<const Eigen::Vector3d>(t.data());
        frame_jacobian(c.frame, data, pinocchio::LOCAL_WORLD_ALIGNED);
        const Eigen::Matrix3d lever_x = pinocchio::skew(lever);
        for (Eigen::Index j : c.support)
          A.col(j).segment<3>(c.row).noalias() =
              J6_.col(j).head<3>() - lever_x * J6_.col(j).tail<3>();
        break;
      }
      case Kind::Python:
        break;
      case Kind::Com: {  // e = (c - c*)[axes], J = J_com[axes] (world axes)
        if (!nb::cast<bool>(get(conf, names::com_ready))) {
          pinocchio::jacobianCenterOfMass(*model_, data, false);
          set_attr(conf, names::com_ready, Py_True);
        }
        Values t = values(get(c.task, names::target), 3, "a CoM target");
        for (size_t i = 0; i < c.axes.size(); ++i) {
          const int a = c.axes[i];
          b[c.row + i] = data.com[0][a] - t.data()[a];
          A.row(c.row + i) = data.Jcom.row(a);
        }
        break;
      }
    }
  }

  void frame_jacobian(Eigen::Index frame, Data &data, pinocchio::ReferenceFrame reference) {
    J6_.setZero();
    pinocchio::getFrameJacobian(*model_, data, pinocchio::FrameIndex(frame), reference, J6_);
  }


  nb::object model_obj_;  // the model of the last build (kept alive)
  const Model *model_;
  Buffer A_buf_, b_buf_;
  Eigen::Index m_, nv_;
  std::vector<Eigen::Index> frames_;
  std::vector<Block> blocks_;
  Data::Matrix6x J6_;
  Eigen::Matrix<double, 6, 6> Jlog6_;
};

class CollisionDamper;
class Integrator;

class StackKernel : public TaskRows {
  friend class Hierarchy;

 public:
  StackKernel(nb::object model, Buffer A, Buffer b, Buffer H, Buffer g, Values scale_rows,
              Values scale_b, Values h_diagonal, Buffer lb, Buffer ub, Values rate_lb,
              Values rate_ub)
      : TaskRows(model, A, b), H_buf_(H), g_buf_(g), lb_buf_(lb), ub_buf_(ub),
        rate_lb_(rate_lb), rate_ub_(rate_ub), difference_(model_->nv) {
    if (H.size() != size_t(nv_ * nv_) || g.size() != size_t(nv_) || lb.size() != size_t(nv_) ||
        ub.size() != size_t(nv_) || rate_lb.size() != size_t(nv_) ||
        rate_ub.size() != size_t(nv_) || scale_rows.size() != size_t(m_) ||
        scale_b.size() != size_t(m_) || h_diagonal.size() != size_t(nv_))
      throw nb::value_error("StackKernel: buffers of inconsistent shapes");
    scale_rows_ = Eigen::Map<const Eigen::VectorXd>(scale_rows.data(), m_);
    scale_b_ = Eigen::Map<const Eigen::VectorXd>(scale_b.data(), m_);
    h_diagonal_ = Eigen::Map<const Eigen::VectorXd>(h_diagonal.data(), nv_);
  }

  void add_diagonal(bool posture, nb::object task, Buffer e, std::vector<Eigen::Index> selection,
                    Values scale, Values ff_scale) {
    const size_t dim = selection.size();
    if (e.size() != dim || scale.size() != dim || ff_scale.size() != dim)
      throw nb::value_error("a diagonal task's buffers of inconsistent sizes");
    check_indices(selection, nv_, "velocity");
    diagonal_.push_back({posture, task, e, std::move(selection),
                         Eigen::Map<const Eigen::VectorXd>(scale.data(), dim),
                         Eigen::Map<const Eigen::VectorXd>(ff_scale.data(), dim)});
  }

  // The position box is written by the kernel once one is added (else left to the caller).
  void add_position_limit(std::vector<Eigen::Index> v, std::vector<Eigen::Index> q,
                          Values lower, Values upper) {
    const size_t n = v.size();
    if (q.size() != n || lower.size() != n || upper.size() != n)
      throw nb::value_error("a position limit's arrays of inconsistent sizes");
    check_indices(v, nv_, "velocity");
    check_indices(q, model_->nq, "configuration");
    limits_.push_back({std::move(v), std::move(q),
                       Eigen::Map<const Eigen::VectorXd>(lower.data(), n),
                       Eigen::Map<const Eigen::VectorXd>(upper.data(), n)});
    bounds_ = true;
  }

  bool writes_bounds() const { return bounds_; }

  // The box alone at conf.q (when its limits were added), as build writes it.
  void write_box(nb::handle conf) {
    if (!bounds_) return;
    Values q = values(get(conf, names::q), size_t(model_->nq), "q");
    write_bounds(Eigen::Map<const Eigen::VectorXd>(q.data(), model_->nq));
  }

  // A whole tick of a stack whose every task and box the kernel writes and which has no
  // general rows: build, daqp over the box, and the step clipped into the box (solver
  // tolerances let it creep ~1e-6 past a bound) into dq. daqp's exitflag (> 0: dq written),
  // or 0 when its solution is not finite (dq untouched).
  int solve(nb::handle conf, double dt, Daqp &daqp, Buffer dq) {
    if (dq.size() != size_t(nv_)) throw nb::value_error("StackKernel.solve: dq of the wrong size");
    build(conf, dt);
    return solve_built(daqp, nullptr, nullptr, nullptr, 0, 0, 0.0, dq.data());
  }

  // The same for a stack with general rows lower <= rows x <= upper (row-major, m x nv),
  // the first mi inequalities and the others equalities (lower = upper): the equalities
  // eliminated first (Daqp.reduce), else (dependent rows, or a failed reduced QP) all rows
  // to daqp as DaqpBackend.solve_stacked gives them; the step clipped into the box into dq.
  // keys: each row's identity (ConstraintRows.keys), which daqp's warm start follows from
  // tick to tick (solve_built), or None.
  int solve_rows(nb::handle conf, double dt, Daqp &daqp, Buffer dq, Values rows, Values lower,
                 Values upper, size_t mi, double rank_tolerance, nb::object keys) {
    const size_t n = size_t(nv_), m = lower.size();
    if (dq.size() != n || rows.size() != m * n || upper.size() != m || mi > m)
      throw nb::value_error("StackKernel.solve_rows: arrays of inconsistent shapes");
    const int64_t *key = nullptr;
    if (!keys.is_none()) {
      Indices k = nb::cast<Indices>(keys);
      if (k.size() != m) throw nb::value_error("StackKernel.solve_rows: one key per row");
      key = k.data();  // (keys holds the array)
    }
    build(conf, dt);
    return solve_built(daqp, rows.data(), lower.data(), upper.data(), m, mi, rank_tolerance,
                       dq.data(), key);
  }

  // Rows the kernel writes itself each tick (Stack._bind_rows, for one layout of the rows:
  // until a contact switches): the Stack's row buffers, the first mi rows inequalities; each
  // contact (a wbik Contact that holds) at its row among the equalities, the support
  // polygons (SupportPolygon, their edges as they are now) at theirs; the scratch Data of
  // the step-end check (None: no check) for the contacts.
  void bind_rows(Buffer rows, Buffer lower, Buffer upper, size_t mi, std::vector<nb::object> contacts,
                 std::vector<Eigen::Index> contact_rows, std::vector<nb::object> polygons,
                 std::vector<Eigen::Index> polygon_rows, double jlog_identity, double drift_cap,
                 nb::object step_data) {
    const size_t m = lower.size();
    if (rows.size() != m * size_t(nv_) || upper.size() != m || mi > m ||
        contact_rows.size() != contacts.size() || polygon_rows.size() != polygons.size())
      throw nb::value_error("StackKernel.bind_rows: arrays of inconsistent shapes");
    bound_.clear();
    bound_polygons_.clear();
    step_frames_.clear();
    step_surface_.clear();
    for (size_t i = 0; i < contacts.size(); ++i) {
      nb::object c = contacts[i];
      const bool surface = nb::cast<int>(c.attr("dim")) == 6;
      const Eigen::Index row = contact_rows[i], dim = surface ? 6 : 3;
      Buffer predicted = nb::cast<Buffer>(c.attr("_predicted"));
      const Eigen::Index frame = nb::cast<Eigen::Index>(c.attr("frame_id"));
      if (row < Eigen::Index(mi) || row + dim > Eigen::Index(m) || predicted.size() != size_t(dim))
        throw nb::value_error("StackKernel.bind_rows: a contact's rows out of range");
      check_frames(*model_, {frame});
      bound_.push_back({c, pinocchio::FrameIndex(frame), surface, row, predicted});
      step_frames_.push_back(frame);
      step_surface_.push_back(surface);
    }
    for (size_t i = 0; i < polygons.size(); ++i) {
      nb::object p = polygons[i];
      Values normals = nb::cast<Values>(p.attr("normals"));
      Values bound = nb::cast<Values>(p.attr("_bound"));
      const Eigen::Index k = Eigen::Index(bound.size()), row = polygon_rows[i];
      if (normals.size() != size_t(2 * k) || row < 0 || row + k > Eigen::Index(mi))
        throw nb::value_error("StackKernel.bind_rows: a polygon's rows out of range");
      bound_polygons_.push_back(
          {row, k, RowMatrix(Eigen::Map<const RowMatrix>(normals.data(), k, 2)),
           Eigen::Map<const Eigen::VectorXd>(bound.data(), k), nb::cast<double>(p.attr("gain"))});
    }
    rows_ = rows;
    rows_lower_ = lower;
    rows_upper_ = upper;
    mi_ = mi;
    jlog_identity_ = jlog_identity;
    drift_cap_ = drift_cap;
    step_data_ = step_data;
    step_end_ = 0.0;
  }

  // A tick of solve_rows with the bound rows written here first (each contact's drift
  // estimate kept in its _predicted, as Contact.rows does), then, when there is a step-end
  // check, how far the contacts end off their poses after the step (step_end_error).
  int solve_bound_rows(nb::handle conf, double dt, Daqp &daqp, Buffer dq, double rank_tolerance) {
    const size_t n = size_t(nv_), m = rows_lower_.size();
    if (dq.size() != n) throw nb::value_error("StackKernel.solve_bound_rows: dq of the wrong size");
    Data &data = use(conf);
    double *rows = rows_.data(), *lower = rows_lower_.data(), *upper = rows_upper_.data();
    step_poses_.clear();
    for (BoundContact &c : bound_) {
      const auto &pose = wrapped<pinocchio::SE3>(c.contact.attr("pose"), "an SE3 pose");
      step_poses_.push_back(&pose);
      const bool has_predicted = nb::cast<bool>(c.contact.attr("_has_predicted"));
      double e[6];
      const size_t dim = c.surface ? 6 : 3;
      contact_error(*model_, data, c.frame, pose, c.surface, jlog_identity_, rows + c.row * n, e,
                    J6_);
      contact_target(e, c.predicted.data(), has_predicted, drift_cap_, dim, lower + c.row);
      std::copy_n(lower + c.row, dim, upper + c.row);
      c.contact.attr("_has_predicted") = true;
    }
    if (!bound_polygons_.empty() && !nb::cast<bool>(get(conf, names::com_ready))) {
      pinocchio::jacobianCenterOfMass(*model_, data, false);
      set_attr(conf, names::com_ready, Py_True);
    }
    for (const BoundPolygon &p : bound_polygons_)
      write_polygon_rows(data, p.normals.data(), p.bound.data(), p.k, std::min(1.0, p.gain * dt),
                   rows + p.row * n, upper + p.row);
    build(conf, dt);
    const int flag = solve_built(daqp, rows, lower, upper, m, mi_, rank_tolerance, dq.data());
    if (flag > 0 && !step_data_.is_none() && !bound_.empty()) {
      Values q = values(get(conf, names::q), size_t(model_->nq), "q");
      step_end_ = step_end_worst(*model_, wrapped<Data>(step_data_, "a pin.Data"), q.data(),
                                 dq.data(), step_frames_, step_poses_, step_surface_);
    }
    return flag;
  }

  // The step-end error of the last solve_bound_rows (0 before one, or with no check).
  double step_end() const { return step_end_; }

  nb::object step_collisions(nb::handle conf, double dt, Daqp &daqp, Buffer dq,
                             CollisionDamper &rows, bool fresh, double rank_tolerance,
                             Integrator &integrate);
  // the fraction of its step the last step_collisions kept (1 before one)
  double step_fraction() const { return fraction_; }
  // seconds step_collisions spent so far in: the collision rows (CollisionNarrow.seconds has
  // their split), the build, the QP, the step check, the integration
  const std::array<double, 5> &seconds() const { return seconds_; }

  // Rows of the compiled tasks at conf's kinematics (raw: e and J), then for all rows:
  // A <- sqrt(W) A, b <- sqrt(W) gain e - dt sqrt(W) (1 - gain) v*, H = A^T A + diag, g = A^T b;
  // then the compiled diagonal tasks' share of g, and the box when its limits were added.
  void build(nb::handle conf, double dt) {
    Data &data = use(conf);
    RowMap A(A_buf_.data(), m_, nv_);
    VectorMap b(b_buf_.data(), m_);
    RowMap H(H_buf_.data(), nv_, nv_);
    VectorMap g(g_buf_.data(), nv_);
    H.setZero();
    g.setZero();
    for (Block &k : blocks_) {
      if (k.compiled) write_rows(k, conf, data, A, b);
      for (Eigen::Index i = k.row; i < k.row + k.dim; ++i) {
        A.row(i) *= scale_rows_[i];
        b[i] *= scale_b_[i];
      }
      nb::object v = get(k.task, names::feedforward);
      if (!v.is_none()) {  // a moving target: feed its velocity forward
        Values ff = values(v, size_t(k.dim), "a task's feedforward");
        b.segment(k.row, k.dim).array() -=
            (dt * k.ff_scale.array()) * Eigen::Map<const Eigen::ArrayXd>(ff.data(), k.dim);
      }
      add_share(k, A, b, H, g);
    }
    for (Eigen::Index i = 0; i < nv_; ++i)  // H's upper triangle from its lower one
      for (Eigen::Index j = i + 1; j < nv_; ++j) H(i, j) = H(j, i);
    H.diagonal() += h_diagonal_;
    if (diagonal_.empty() && !bounds_) return;
    Values q = values(get(conf, names::q), size_t(model_->nq), "q");
    const Eigen::Map<const Eigen::VectorXd> qv(q.data(), model_->nq);
    for (Diagonal &d : diagonal_) add_diagonal_rows(d, qv, g, dt);
    if (bounds_) write_bounds(qv);
  }

 private:
  // H's lower triangle += A_k^T A_k, g += A_k^T b_k, over the block's support.
  void add_share(Block &k, const RowMap &A, const VectorMap &b, RowMap &H, VectorMap &g) {
    if (k.dim == 6) return add_share_of<6>(k, A, b, H, g);
    if (k.dim == 3) return add_share_of<3>(k, A, b, H, g);
    const auto rows = A.middleRows(k.row, k.dim);
    const auto bk = b.segment(k.row, k.dim);
    if (k.support.empty()) {
      H.selfadjointView<Eigen::Lower>().rankUpdate(rows.transpose());
      g.noalias() += rows.transpose() * bk;
      return;
    }
    const Eigen::Index s = Eigen::Index(k.support.size());
    for (Eigen::Index j = 0; j < s; ++j) k.M.col(j) = rows.col(k.support[j]);
    k.MtM.noalias() = k.M.transpose().lazyProduct(k.M);
    for (Eigen::Index a = 0; a < s; ++a) {
      for (Eigen::Index c = 0; c <= a; ++c) H(k.support[a], k.support[c]) += k.MtM(a, c);
      g[k.support[a]] += k.M.col(a).dot(bk);
    }
  }

  // The same for a block of Dim rows (a pose's 6; a position's, an orientation's, the CoM's
  // 3): its columns (the support's, or all) gathered column-major, so that each entry of
  // A_k^T A_k is a dot product of fixed size (at these sizes 2-3x faster than Eigen's
  // dynamic-size products).
  template <int Dim>
  void add_share_of(Block &k, const RowMap &A, const VectorMap &b, RowMap &H, VectorMap &g) {
    const bool all = k.support.empty();
    const Eigen::Index s = all ? nv_ : Eigen::Index(k.support.size());
    const auto column = [&](Eigen::Index j) { return all ? j : k.support[size_t(j)]; };
    k.M.resize(Dim, s);  // (allocated at the first build only)
    Eigen::Map<Eigen::Matrix<double, Dim, Eigen::Dynamic>> M(k.M.data(), Dim, s);
    const auto rows = A.template middleRows<Dim>(k.row);
    for (Eigen::Index j = 0; j < s; ++j) M.col(j) = rows.col(column(j));
    const Eigen::Matrix<double, Dim, 1> bk = b.template segment<Dim>(k.row);
    for (Eigen::Index a = 0; a < s; ++a) {
      const Eigen::Index i = column(a);
      const auto ma = M.col(a);
      double *Hi = &H(i, 0);
      for (Eigen::Index c = 0; c <= a; ++c) Hi[column(c)] += ma.dot(M.col(c));
      g[i] += ma.dot(bk);
    }
  }

  // e = (q (-) q*)[selection] (posture) or 0; g[selection] += weight gain e
  // - weight (1 - gain) dt v* (its feedforward, when a motion sets one).
  void add_diagonal_rows(Diagonal &d, const Eigen::Map<const Eigen::VectorXd> &q, VectorMap &g,
                         double dt) {
    double *e = d.e.data();
    const size_t dim = d.selection.size();
    if (d.posture) {
      Values target = values(get(d.task, names::target), size_t(model_->nq), "a posture target");
      pinocchio::difference(*model_, Eigen::Map<const Eigen::VectorXd>(target.data(), model_->nq),
                            q, difference_);
      for (size_t i = 0; i < dim; ++i) e[i] = difference_[d.selection[i]];
    } else {
      std::fill(e, e + dim, 0.0);
    }
    nb::object v = get(d.task, names::feedforward);
    if (v.is_none()) {
      for (size_t i = 0; i < dim; ++i) g[d.selection[i]] += d.scale[i] * e[i];
    } else {
      Values ff = values(v, dim, "a task's feedforward");
      for (size_t i = 0; i < dim; ++i)
        g[d.selection[i]] += d.scale[i] * e[i] - d.ff_scale[i] * dt * ff.data()[i];
    }
  }

  // lb, ub = the rate box (the Stack's cache for this dt), then each position box clipped into
  // it: lower - q and upper - q, each clipped into [lb, ub].
  void write_bounds(const Eigen::Map<const Eigen::VectorXd> &q) {
    VectorMap lb(lb_buf_.data(), nv_), ub(ub_buf_.data(), nv_);
    lb = Eigen::Map<const Eigen::VectorXd>(rate_lb_.data(), nv_);
    ub = Eigen::Map<const Eigen::VectorXd>(rate_ub_.data(), nv_);
    for (const PositionLimit &l : limits_) {
      for (size_t i = 0; i < l.v.size(); ++i) {
        const Eigen::Index v = l.v[i];
        const double low = lb[v], high = ub[v];
        lb[v] = std::min(std::max(l.lower[i] - q[l.q[i]], low), high);
        ub[v] = std::min(std::max(l.upper[i] - q[l.q[i]], low), high);
      }
    }
  }

  // daqp on the built QP and the rows (Daqp.solve_rows); the step clipped into dq.
  //
  // The last step's active set is tried first (ActiveSetGuess) when there are no equality rows:
  // its bounds, and its active rows by key (the rows of one collision pair, one polygon edge
  // keep theirs from tick to tick; key null: rows unknown, tried only without rows). When
  // the guess does not decide the tick, that active set starts daqp (see Daqp.solve_rows'
  // warm).
  int solve_built(Daqp &daqp, const double *rows, const double *lower, const double *upper,
                  size_t m, size_t mi, double rank_tolerance, double *dq,
                  const int64_t *key = nullptr) {
    const size_t n = size_t(nv_);
    x_.resize(n);
    const bool known = guess_ && active_.size() == n;  // the last step's active bounds
    bool guessed = false;
    int flag = 0;
    const double *row_lam = nullptr;  // the rows' multipliers, when a guess held
    // the rows the last step held (by key), for the guess and daqp's warm start
    const int *held = known && m && key != nullptr ? held_rows(m, lower, upper, key) : nullptr;
    if (known && (m == 0 || (m == mi && held != nullptr))) {
      // no equality rows: the last step's active set tried first
      row_lam_.resize(m);
      if (set_guess_.solve(H_buf_.data(), g_buf_.data(), lb_buf_.data(), ub_buf_.data(),
                           active_.data(), nv_, rows, lower, upper, Eigen::Index(m), x_.data(),
                           held, row_lam_.data())) {
        guessed = true;
        flag = 1;
        row_lam = row_lam_.data();
      }
    }
    if (!guessed) {  // (with equality rows, the guess is tried on the QP they reduce to)
      const int *warm = known ? warm_start(lb_buf_.data(), ub_buf_.data(), m, held) : nullptr;
      flag = daqp.solve_rows(H_buf_.data(), g_buf_.data(), lb_buf_.data(), ub_buf_.data(), rows,
                             lower, upper, n, m, mi, rank_tolerance, x_.data(),
                             known ? active_.data() : nullptr, known ? &set_guess_ : nullptr,
                             &guessed, warm);
      row_lam = guessed ? nullptr : daqp.rows_lam();
    }
    if (flag <= 0) return flag;
    if (!clip_into(x_.data(), lb_buf_.data(), ub_buf_.data(), dq, n)) return 0;
    guessed_ += guessed;
    remember_active(dq, lb_buf_.data(), ub_buf_.data());
    remember_rows(row_lam, mi, key);
    return flag;
  }

  // The rows among this tick's m (bounds lower, upper; by key) that the last step held at a
  // bound, as ActiveSetGuess takes them (3 at the lower bound, 1 at the upper, 0 not held),
  // each where it has that bound.
  const int *held_rows(size_t m, const double *lower, const double *upper, const int64_t *key) {
    held_rows_.assign(m, 0);
    for (size_t j = 0; j < m; ++j) {
      const auto at = std::lower_bound(active_rows_.begin(), active_rows_.end(),
                                        std::make_pair(key[j], 0));
      if (at != active_rows_.end() && at->first == key[j])
        held_rows_[j] = sense_at(at->second == 3 ? lower[j] : upper[j], at->second);
    }
    return held_rows_.data();
  }

  // daqp's starting senses (Daqp.solve_rows' warm) under the box [lb, ub] for this tick's
  // m rows: the last step's active bounds, each where it has a bound, and the rows held
  // (held_rows; null: none).
  const int *warm_start(const double *lb, const double *ub, size_t m, const int *held) {
    const size_t n = size_t(nv_);
    warm_.assign(n + m, 0);
    for (size_t i = 0; i < n; ++i)
      warm_[i] = active_[i] < 0 ? sense_at(lb[i], 3) : active_[i] > 0 ? sense_at(ub[i], 1) : 0;
    if (held != nullptr) std::copy_n(held, m, warm_.begin() + n);
    return warm_.data();
  }
  // a bound that is no bound (NO_BOUND) is never in a working set
  static int sense_at(double bound, int sense) { return std::abs(bound) < NO_BOUND ? sense : 0; }

  // The step dq's active set under the box [lb, ub] and daqp's last solve's mi inequality
  // rows: the next tick's guess and warm start.
  void remember(const Daqp &daqp, const double *dq, const double *lb, const double *ub,
                size_t mi, const int64_t *key) {
    remember_active(dq, lb, ub);
    remember_rows(daqp.rows_lam(), mi, key);
  }

  // The inequality rows (by key) the last solve holds at a bound, from their multipliers
  // (lam: daqp's sign convention; null: none held): the next tick's guess and warm start.
  void remember_rows(const double *lam, size_t mi, const int64_t *key) {
    active_rows_.clear();
    if (key == nullptr || lam == nullptr) return;
    for (size_t j = 0; j < mi; ++j)
      if (lam[j] != 0.0) active_rows_.emplace_back(key[j], lam[j] > 0.0 ? 1 : 3);
    std::sort(active_rows_.begin(), active_rows_.end());
  }

  // Which bounds the step dq (clipped into the box) holds: the next tick's guess (ActiveSetGuess).
  void remember_active(const double *dq, const double *lb, const double *ub) {
    active_.resize(size_t(nv_));
    for (Eigen::Index i = 0; i < nv_; ++i)
      active_[i] = dq[i] <= lb[i] + ACTIVE_TOLERANCE ? -1 : dq[i] >= ub[i] - ACTIVE_TOLERANCE ? 1 : 0;
  }
  static constexpr double ACTIVE_TOLERANCE = 1e-9;  // a step this near a bound holds it

  // the last step's active set and guess count kept, and put back: a tick solved again
  // (rows added) starts from the same guess and warm start as its first solve
  void keep_guess() {
    kept_active_ = active_;
    kept_active_rows_ = active_rows_;
    kept_guessed_ = guessed_;
    kept_gave_up_ = set_guess_.gave_up;
  }
  void put_back_guess() {
    active_ = kept_active_;
    active_rows_ = kept_active_rows_;
    guessed_ = kept_guessed_;
    set_guess_.gave_up = kept_gave_up_;
  }

 public:
  bool guess_ = true;   // ActiveSetGuess tried first (false: daqp solves every tick)
  size_t guessed_ = 0;  // ticks the guess solved
  int last_flag_ = 0;   // daqp's exitflag of the last step (stack_step)
  double fraction_ = 1.0;  // step_collisions' step fraction
  std::array<double, 5> seconds_{};
  const ActiveSetGuess &set_guess() const { return set_guess_; }
 private:

  struct BoundContact {
    nb::object contact;  // read each tick: its pose, whether it holds a prediction
    pinocchio::FrameIndex frame;
    bool surface;
    Eigen::Index row;
    Buffer predicted;
  };
  struct BoundPolygon {
    Eigen::Index row, k;
    RowMatrix normals;
    Eigen::VectorXd bound;
    double gain;
  };

  static void check_indices(const std::vector<Eigen::Index> &index, Eigen::Index n,
                            const char *what) {
    for (Eigen::Index i : index)
      if (i < 0 || i >= n) throw nb::value_error((std::string(what) + " index out of range").c_str());
  }

  Buffer H_buf_, g_buf_, lb_buf_, ub_buf_;
  Values rate_lb_, rate_ub_;  // the Stack's rate box, refreshed by it when dt changes
  Eigen::VectorXd scale_rows_, scale_b_, h_diagonal_;
  std::vector<Diagonal> diagonal_;
  std::vector<PositionLimit> limits_;
  bool bounds_ = false;
  Eigen::VectorXd difference_;
  std::vector<double> x_;       // solve's scratch: daqp's solution
  std::vector<int> active_;  // the last step's active bounds (-1 lower, 1 upper, 0 free)
  std::vector<std::pair<int64_t, int>> active_rows_;  // ... and rows: (key, sense), sorted
  std::vector<int> kept_active_;  // keep_guess's
  std::vector<std::pair<int64_t, int>> kept_active_rows_;
  size_t kept_guessed_ = 0;
  bool kept_gave_up_ = false;
  std::vector<int> warm_;                              // daqp's starting senses (scratch)
  std::vector<int> held_rows_;   // the rows the last step held, this tick (scratch) ...
  std::vector<double> row_lam_;  // ... and the guess's multipliers
  ActiveSetGuess set_guess_;  // the last step's active set, tried first
  // bind_rows': the rows the kernel writes, their buffers, the step-end check
  std::vector<BoundContact> bound_;
  std::vector<BoundPolygon> bound_polygons_;
  Buffer rows_, rows_lower_, rows_upper_;
  size_t mi_ = 0;
  double jlog_identity_ = 0.0, drift_cap_ = 0.0, step_end_ = 0.0;
  nb::object step_data_;
  std::vector<Eigen::Index> step_frames_;  // the bound contacts' frames and kinds, ...
  std::vector<int> step_surface_;
  std::vector<const pinocchio::SE3 *> step_poses_;  // ... and their poses this tick
};

// HierarchicalSolver's levels in one call (wbik/solvers/hierarchical.py gives the method,
// which this mirrors): level k's QP (its StackKernel's H and g) under the box, the general
// rows and, below the top, the equalities A_j dq = A_j dq_{k-1} of the levels j above (their
// dense rows and their diagonal tasks' rows, the zero rows left out), eliminated on the
// level's own H and g (Daqp.reduce), or where that does not apply conditioned by
// H + rho E^T E and g - rho E^T f and solved by Daqp.solve_rows.
class Hierarchy {
 public:
  // levels: their StackKernels; diagonal_rows: each level's constant rows sqrt(W) I[selection]
  // (k x nv); steps: (levels x nv), each level's solution after a solve; box: None, or the
  // StackKernel whose box (its lb and ub) each solve writes first.
  Hierarchy(std::vector<nb::object> levels, std::vector<Values> diagonal_rows, Buffer lb,
            Buffer ub, Buffer steps, double conditioning, nb::object box)
      : levels_(levels), lb_(lb), ub_(ub), steps_(steps), conditioning_(conditioning),
        box_obj_(box), box_(box.is_none() ? nullptr : nb::cast<StackKernel *>(box)) {
    if (box_ && (box_->lb_buf_.data() != lb.data() || box_->ub_buf_.data() != ub.data()))
      throw nb::value_error("Hierarchy: the box is written into the box kernel's buffers");
    if (levels.empty() || diagonal_rows.size() != levels.size())
      throw nb::value_error("Hierarchy: one diagonal-rows array per level");
    for (nb::handle level : levels) kernels_.push_back(nb::cast<StackKernel *>(level));
    nv_ = kernels_[0]->nv_;
    for (size_t k = 0; k < levels.size(); ++k) {
      const Values &d = diagonal_rows[k];
      if (kernels_[k]->nv_ != nv_ || d.size() % size_t(nv_) != 0)
        throw nb::value_error("Hierarchy: levels of different nv");
      diagonal_.emplace_back(Eigen::Map<const RowMatrix>(d.data(), d.size() / nv_, nv_));
    }
    if (lb.size() != size_t(nv_) || ub.size() != size_t(nv_) ||
        steps.size() != levels.size() * size_t(nv_))
      throw nb::value_error("Hierarchy: buffers of inconsistent shapes");
  }

  Eigen::Index nv() const { return nv_; }

  // daqp's exitflag of the last level (> 0: every level solved, steps written), or that of
  // the first level that failed (<= 0; 0 also for a solution that is not finite): the
  // caller then solves the levels in Python (dropping a level, elastic mode).
  //
  // keys: the rows' keys (ConstraintRows.keys) or None. Each level first tries the bounds it
  // held at the last tick (ActiveSetGuess: on its QP when it has no rows, else on the QP its
  // equalities reduce to, the rows all inactive), then daqp starts from those bounds and the
  // rows it held (StackKernel.solve_built's warm start); neither when the levels'
  // guess_active_bounds is off. daqp's iterations add up in `daqp`.
  int solve(nb::handle conf, double dt, Daqp &daqp, nb::object rows_obj, nb::object lower_obj,
            nb::object upper_obj, size_t mi, double rank_tolerance, nb::object keys) {
    const Eigen::Index n = nv_;
    size_t m = 0;
    const double *rows = nullptr, *lower = nullptr, *upper = nullptr;
    const int64_t *key = nullptr;
    Values rows_v, lower_v, upper_v;
    Indices keys_v;
    if (!rows_obj.is_none()) {
      rows_v = nb::cast<Values>(rows_obj);
      lower_v = nb::cast<Values>(lower_obj);
      upper_v = nb::cast<Values>(upper_obj);
      m = lower_v.size();
      if (rows_v.size() != m * size_t(n) || upper_v.size() != m || mi > m)
        throw nb::value_error("Hierarchy.solve: rows of inconsistent shapes");
      rows = rows_v.data(), lower = lower_v.data(), upper = upper_v.data();
      if (!keys.is_none()) {
        keys_v = nb::cast<Indices>(keys);
        if (keys_v.size() != m) throw nb::value_error("Hierarchy.solve: one key per row");
        key = keys_v.data();
      }
    }
    if (box_) box_->write_box(conf);
    // each level has its own work buffers and its own copy of daqp (whose buffers then keep
    // that level's sizes: shared, they would be reallocated at every level of every tick)
    if (work_.size() != kernels_.size() ||
        std::memcmp(&work_[0].daqp.settings_, &daqp.settings_, sizeof(DAQPSettings)) != 0)
      work_.assign(kernels_.size(), Work{daqp});
    kept_rows_ = 0;
    Eigen::VectorXd &x = x_;
    x.resize(n);
    int flag = 0;
    for (size_t k = 0; k < kernels_.size(); ++k) {
      StackKernel &level = *kernels_[k];
      Work &w = work_[k];
      const size_t iterations = w.daqp.iterations_;
      level.build(conf, dt);
      Eigen::Map<const RowMatrix> H(level.H_buf_.data(), n, n);
      Eigen::Map<const Eigen::VectorXd> g(level.g_buf_.data(), n);
      const Eigen::Index mk = kept_rows_;
      const auto kept = kept_.topRows(mk);
      // the level's last active set (n bounds, the rows), the levels' rows beyond: none
      const bool known = level.guess_ && level.active_.size() == size_t(n);
      if (known) {
        level.warm_start(lb_.data(), ub_.data(), m,
                         m && key != nullptr ? level.held_rows(m, lower, upper, key) : nullptr);
        level.warm_.resize(size_t(n) + m + size_t(mk), 0);
      }
      const int *warm = known ? level.warm_.data() : nullptr;
      // the last step's active bounds tried first (ActiveSetGuess), as a weighted tick does,
      // on the level's QP when it has no rows, else on the QP its equalities reduce to
      const int *active = known ? level.active_.data() : nullptr;
      ActiveSetGuess *guess = known ? &level.set_guess_ : nullptr;
      bool guessed = false;
      if (mk == 0) {
        if (known && m == 0)
          guessed = guess->solve(H.data(), g.data(), lb_.data(), ub_.data(), active, n, nullptr,
                                 nullptr, nullptr, 0, x.data());
        flag = guessed ? 1 :
            w.daqp.solve_rows(H.data(), g.data(), lb_.data(), ub_.data(), rows, lower, upper,
                              size_t(n), m, mi, rank_tolerance, x.data(), active, guess,
                              &guessed, warm);
      } else {
        w.f.noalias() = kept * x;  // (x: the level above's solution)
        // the rows: the inequalities, the general equalities, then the levels' above
        const size_t mr = m + size_t(mk);
        w.R.resize(Eigen::Index(mr), n);
        w.lower.resize(Eigen::Index(mr));
        w.upper.resize(Eigen::Index(mr));
        if (m) {
          w.R.topRows(Eigen::Index(m)) = Eigen::Map<const RowMatrix>(rows, Eigen::Index(m), n);
          w.lower.head(Eigen::Index(m)) = Eigen::Map<const Eigen::VectorXd>(lower, Eigen::Index(m));
          w.upper.head(Eigen::Index(m)) = Eigen::Map<const Eigen::VectorXd>(upper, Eigen::Index(m));
        }
        w.R.bottomRows(mk) = kept;
        w.lower.tail(mk) = w.f;
        w.upper.tail(mk) = w.f;
        // the rows widened to hold the level above's step x (daqp leaves it slightly
        // outside: HierarchicalSolver._solve_level says why)
        if (m) {
          w.Rx.noalias() = w.R.topRows(Eigen::Index(m)) * x;
          for (Eigen::Index i = 0; i < Eigen::Index(m); ++i) {
            const bool equality = i >= Eigen::Index(mi);
            w.lower[i] = equality ? w.Rx[i] : std::min(w.lower[i], w.Rx[i]);
            w.upper[i] = equality ? w.Rx[i] : std::max(w.upper[i], w.Rx[i]);
          }
        }
        // the equalities eliminated on the level's own H (where the conditioning vanishes),
        // else the conditioned QP (HierarchicalSolver._solve_level, which this mirrors)
        const Factors factors{level.A_buf_.data(), level.m_, level.h_diagonal_.data()};
        flag = w.daqp.reduce(H.data(), g.data(), lb_.data(), ub_.data(), w.R.data(),
                             Eigen::Index(mi), w.lower.data(), w.upper.data(),
                             w.R.data() + mi * size_t(n), Eigen::Index(mr - mi),
                             w.lower.data() + mi, n, rank_tolerance, x.data(), active, guess,
                             &guessed, warm, level.m_ == 0, &factors);
        if (flag <= 0 || !std::isfinite(x.sum())) {
          guessed = false;
          H_ = H;
          H_.noalias() += conditioning_ * kept.transpose() * kept;
          g_ = g;
          g_.noalias() -= conditioning_ * kept.transpose() * w.f;
          flag = w.daqp.solve_rows(H_.data(), g_.data(), lb_.data(), ub_.data(), w.R.data(),
                                   w.lower.data(), w.upper.data(), size_t(n), mr, mi,
                                   rank_tolerance, x.data(), nullptr, nullptr, nullptr, warm);
        }
      }
      daqp.iterations_ += w.daqp.iterations_ - iterations;
      if (flag <= 0) return flag;
      if (!std::isfinite(x.sum())) return 0;
      level.guessed_ += guessed;
      // (a guess that decided holds no row: rows_lam() is null after one in reduce, and the
      // level's own guess runs only without rows, mi = 0)
      level.remember(w.daqp, x.data(), lb_.data(), ub_.data(), mi, key);
      Eigen::Map<Eigen::VectorXd>(steps_.data() + k * size_t(n), n) = x;
      if (k + 1 < kernels_.size()) keep(level, diagonal_[k]);
    }
    return flag;
  }

  // The last level's step clipped into the box, into dq (nv values): false when it is not
  // finite.
  bool clipped_step(double *dq) const {
    return clip_into(steps_.data() + (kernels_.size() - 1) * size_t(nv_), lb_.data(),
                     ub_.data(), dq, size_t(nv_));
  }

  int last_flag_ = 0;  // solve's flag in the last step (hierarchy_step)

 private:
  // The kept rows (kept_'s first kept_rows_) gain the level's dense rows and its diagonal
  // rows, the zero rows left out.
  void keep(const StackKernel &level, const RowMatrix &diagonal) {
    const Eigen::Map<const RowMatrix> A(level.A_buf_.data(), level.m_, nv_);
    Eigen::Index &r = kept_rows_;
    if (kept_.rows() < r + A.rows() + diagonal.rows())  // (grown once: then kept as it is)
      kept_.conservativeResize(r + A.rows() + diagonal.rows(), nv_);
    auto append = [&](const auto &M) {
      for (Eigen::Index i = 0; i < M.rows(); ++i)
        if ((M.row(i).array() != 0.0).any()) kept_.row(r++) = M.row(i);
    };
    append(A);
    append(diagonal);
  }

  // a level's work: its rows (the general rows, then those of the levels above), their
  // bounds, and its copy of daqp
  struct Work {
    Daqp daqp;
    RowMatrix R;
    Eigen::VectorXd f, lower, upper, Rx;
  };

  std::vector<nb::object> levels_;  // (kept alive)
  std::vector<StackKernel *> kernels_;
  std::vector<RowMatrix> diagonal_;
  Buffer lb_, ub_, steps_;
  double conditioning_;
  nb::object box_obj_;  // (kept alive)
  StackKernel *box_;
  Eigen::Index nv_;
  std::vector<Work> work_;
  RowMatrix kept_, H_;  // the levels' rows kept (the first kept_rows_), the conditioned H
  Eigen::Index kept_rows_ = 0;
  Eigen::VectorXd g_, x_;
};

// q (+) v on the manifold, each limited joint kept no further outside its range than it was
// (Configuration.integrate), then the kinematics pass: all joint Jacobians and the frames
// (`frames`, or all when empty), into the Configuration's data.
class Integrator {
 public:
  Integrator(nb::object model, nb::object data, std::vector<Eigen::Index> limited,
             Values lower, Values upper, std::vector<Eigen::Index> frames)
      : model_obj_(model), data_obj_(data), model_(wrapped<Model>(model, "a pin.Model")),
        data_(wrapped<Data>(data, "a pin.Data")), limited_(std::move(limited)),
        frames_(std::move(frames)) {
    if (lower.size() != limited_.size() || upper.size() != limited_.size())
      throw nb::value_error("Integrator: limits of inconsistent sizes");
    for (Eigen::Index k : limited_)
      if (k < 0 || k >= model_.nq) throw nb::value_error("Integrator: index out of range");
    check_frames(model_, frames_);
    lower_ = Eigen::Map<const Eigen::VectorXd>(lower.data(), lower.size());
    upper_ = Eigen::Map<const Eigen::VectorXd>(upper.data(), upper.size());
  }

  // A new q array, or None when q (+) v is not finite (then nothing is changed).
  nb::object operator()(Values q, Values v) {
    if (v.size() != size_t(model_.nv)) throw nb::value_error("Integrator: v of the wrong size");
    return take(q, v.data());
  }

  // the same with v as nv raw values
  nb::object take(Values q, const double *v) {
    if (q.size() != size_t(model_.nq)) throw nb::value_error("Integrator: q of the wrong size");
    const Eigen::Map<const Eigen::VectorXd> q0(q.data(), model_.nq);
    double *out;
    nb::object q_new = new_vector(size_t(model_.nq), out);
    Eigen::Map<Eigen::VectorXd> q1(out, model_.nq);
    pinocchio::integrate(model_, q0, Eigen::Map<const Eigen::VectorXd>(v, model_.nv), q1);
    if (!std::isfinite(q1.squaredNorm())) return nb::none();
    for (size_t i = 0; i < limited_.size(); ++i) {
      const Eigen::Index k = limited_[i];
      const double old = q0[k];
      q1[k] = std::min(std::max(q1[k], std::min(lower_[i], old)), std::max(upper_[i], old));
    }
    kinematics_pass(model_, data_, q1, frames_);
    return q_new;
  }

 private:
  nb::object model_obj_, data_obj_;  // kept alive
  const Model &model_;
  Data &data_;
  std::vector<Eigen::Index> limited_, frames_;
  Eigen::VectorXd lower_, upper_;
};

// StackKernel.step: solve() and, when it gives a step, the step taken by the Configuration's
// Integrator (q (+) dq, the clamp, the kinematics pass into its data): the new q, or None when
// there is none (the kernel's last_flag: daqp's exitflag <= 0, or 0 for a step that is not
// finite, dq untouched; > 0 when q (+) dq is not finite, dq written).
nb::object stack_step(StackKernel &kernel, nb::handle conf, double dt, Daqp &daqp, Buffer dq,
                      Integrator &integrate) {
  kernel.last_flag_ = kernel.solve(conf, dt, daqp, dq);
  if (kernel.last_flag_ <= 0) return nb::none();
  return integrate.take(nb::cast<Values>(get(conf, names::q)), dq.data());
}

// Hierarchy.step: solve() for a stack without general rows and, when every level solved,
// the last level's step clipped into the box (into dq) taken by the Configuration's
// Integrator: the new q, or None when there is none (last_flag: solve's flag, <= 0) or when q
// (+) dq is not finite (last_flag > 0, dq written).
nb::object hierarchy_step(Hierarchy &hierarchy, nb::handle conf, double dt, Daqp &daqp,
                          double rank_tolerance, Buffer dq, Integrator &integrate) {
  if (dq.size() != size_t(hierarchy.nv()))
    throw nb::value_error("Hierarchy.step: dq of the wrong size");
  int &flag = hierarchy.last_flag_;
  flag = hierarchy.solve(conf, dt, daqp, nb::none(), nb::none(), nb::none(), 0, rank_tolerance,
                         nb::none());
  if (flag > 0 && !hierarchy.clipped_step(dq.data())) flag = 0;
  if (flag <= 0) return nb::none();
  return integrate.take(nb::cast<Values>(get(conf, names::q)), dq.data());
}

// A tick of solve_bound_rows, then, when it gives a step (last_flag_ > 0) that ends every
// bound contact within `tolerance` of its pose (or there is no step-end check), the step
// taken by conf's integration: the new q. None otherwise, or when q (+) dq is not finite:
// then the caller finishes the tick from last_flag_ (dq written when > 0, step_end set).
nb::object stack_step_bound_rows(StackKernel &kernel, nb::handle conf, double dt, Daqp &daqp,
                                 Buffer dq, double rank_tolerance, double tolerance,
                                 Integrator &integrate) {
  kernel.last_flag_ = kernel.solve_bound_rows(conf, dt, daqp, dq, rank_tolerance);
  if (kernel.last_flag_ <= 0 || !(kernel.step_end() <= tolerance)) return nb::none();
  return integrate.take(nb::cast<Values>(get(conf, names::q)), dq.data());
}

// contact_error's e as a new array (Contact.residual), J written.
nb::object contact_residual(nb::handle conf, Eigen::Index frame, nb::handle pose, bool surface,
                            double jlog_identity, Buffer J) {
  double *e;
  nb::object e_new = new_vector(surface ? 6 : 3, e);
  contact_error(conf, frame, pose, surface, jlog_identity, J, e);
  return e_new;
}

// A holding contact's rows J dq = f (Contact.rows): J and e as contact_error gives them, f
// as contact_target does.
void contact_rows(nb::handle conf, Eigen::Index frame, nb::handle pose, bool surface,
                  double jlog_identity, Buffer predicted, bool has_predicted, double drift_cap,
                  Buffer E, Buffer f) {
  const size_t dim = surface ? 6 : 3;
  if (predicted.size() != dim || f.size() != dim)
    throw nb::value_error("contact_rows: predicted or f of the wrong size");
  double e[6];
  contact_error(conf, frame, pose, surface, jlog_identity, E, e);
  contact_target(e, predicted.data(), has_predicted, drift_cap, dim, f.data());
}

// The support polygon's rows (SupportPolygon.rows), from the CoM and its Jacobian that
// `data` holds.
void polygon_rows(nb::handle data_obj, Values normals, Values bound, double scale, Buffer rows,
                  Buffer upper) {
  const Data &data = wrapped<Data>(data_obj, "a pin.Data");
  const Eigen::Index k = bound.size(), nv = data.Jcom.cols();
  if (normals.size() != size_t(2 * k) || rows.size() != size_t(k * nv) ||
      upper.size() != size_t(k))
    throw nb::value_error("polygon_rows: arrays of inconsistent sizes");
  write_polygon_rows(data, normals.data(), bound.data(), k, scale, rows.data(), upper.data());
}

// How far the holding contacts would end off their poses after the step (StepEndCheck).
double step_end_error(nb::handle model_obj, nb::handle data_obj, Values q, Values dq,
                      std::vector<Eigen::Index> frames, std::vector<nb::object> poses,
                      std::vector<int> surface) {
  const Model &model = wrapped<Model>(model_obj, "a pin.Model");
  Data &data = wrapped<Data>(data_obj, "a pin.Data");
  if (q.size() != size_t(model.nq) || dq.size() != size_t(model.nv) ||
      poses.size() != frames.size() || surface.size() != frames.size())
    throw nb::value_error("step_end_error: arrays of inconsistent sizes");
  check_frames(model, frames);
  std::vector<const pinocchio::SE3 *> targets;
  for (nb::handle pose : poses) targets.push_back(&wrapped<pinocchio::SE3>(pose, "an SE3 pose"));
  return step_end_worst(model, data, q.data(), dq.data(), frames, targets, surface);
}

// A frame's errors to its target (FrameTask.errors): |log6(T*^-1 T)|, |p - p*| and the angle
// of R*^T R, from data's frame placement (updated by the caller's kinematics pass).
nb::tuple frame_errors(nb::handle data_obj, Eigen::Index frame, nb::handle target_obj) {
  const Data &data = wrapped<Data>(data_obj, "a pin.Data");
  const auto &target = wrapped<pinocchio::SE3>(target_obj, "an SE3 target");
  if (frame < 0 || frame >= Eigen::Index(data.oMf.size()))
    throw nb::value_error("frame_errors: frame index out of range");
  const pinocchio::SE3 error = target.actInv(data.oMf[size_t(frame)]);
  const Eigen::Matrix<double, 6, 1> v = pinocchio::log6(error).toVector();
  return nb::make_tuple(v.norm(), error.translation().norm(), v.tail<3>().norm());
}

// A copy of `pose` when it is a pin.SE3 whose rotation is orthonormal with determinant +1 to
// `tolerance` and whose translation is at most `largest` long (what wbik.tasks.frame.as_pose
// accepts as is); None otherwise (not an SE3, not rigid, NaN), for as_pose to say what is wrong.
nb::object checked_pose(nb::handle pose, double tolerance, double largest) {
  const pinocchio::SE3 *given = wrapped_or_null<pinocchio::SE3>(pose);
  if (given == nullptr) return nb::none();
  const pinocchio::SE3 &M = *given;
  const Eigen::Matrix3d &R = M.rotation();
  const bool rigid = ((R * R.transpose() - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() <=
                      tolerance) &&
                     std::abs(R.determinant() - 1.0) <= tolerance &&
                     M.translation().squaredNorm() <= largest * largest;
  if (!rigid) return nb::none();  // (NaN compares false: not rigid)
  bp::object copy{pinocchio::SE3(M)};
  return nb::steal(bp::incref(copy.ptr()));
}

// A new pin.SE3 with the rotation of `pose` (a pin.SE3) and `position` as its translation
// (FrameTask.set_target_position's per-tick path), when position is 3 finite numbers of
// magnitude at most `largest` (what wbik.errors.as_vector3 accepts); None otherwise (not an
// SE3, another size, NaN, too large), for as_vector3 to say what is wrong.
nb::object moved_pose(nb::handle pose, Values position, double largest) {
  const pinocchio::SE3 *M = wrapped_or_null<pinocchio::SE3>(pose);
  if (M == nullptr || position.size() != 3) return nb::none();
  const Eigen::Map<const Eigen::Vector3d> p(position.data());
  if (!(p.cwiseAbs().maxCoeff() <= largest)) return nb::none();  // (NaN compares false)
  bp::object moved{pinocchio::SE3(M->rotation(), p)};
  return nb::steal(bp::incref(moved.ptr()));
}

// A closed form's solutions as configurations, as AnalyticIK._branches gives them (the same
// operations, so the same numbers): each angle of a solution Q (a row of the chain's angles)
// shifted by the whole turns nearest the reference's angle; when some angle is then outside
// its limits, every angle outside shifted into them (toward the nearer limit), angles within
// 1e-12 of a limit put on it, and the rows still outside dropped; the rows sorted (stably) by
// squared distance to the reference's angles, each written into a copy of the reference (a
// continuous joint as its cos and sin).
class AnalyticBranches {
 public:
  // q_index: the chain's joints' first q coordinate; continuous: whether each is a full turn
  // (cos, sin); lo, hi: their limits (+-inf when none)
  AnalyticBranches(std::vector<Eigen::Index> q_index, std::vector<int> continuous, Values lo,
                   Values hi)
      : q_index_(std::move(q_index)), continuous_(std::move(continuous)),
        lo_(lo.data(), lo.data() + lo.size()), hi_(hi.data(), hi.data() + hi.size()) {
    const size_t n = q_index_.size();
    if (continuous_.size() != n || lo_.size() != n || hi_.size() != n)
      throw nb::value_error("AnalyticBranches: arrays of inconsistent sizes");
    for (Eigen::Index i : q_index_)
      if (i < 0) throw nb::value_error("AnalyticBranches: negative index");
  }

  // Q: solutions x chain angles (any strides); ref: the reference q. A new k x nq array.
  nb::object operator()(nb::ndarray<const double, nb::ndim<2>, nb::device::cpu> Q, Values ref) {
    const size_t n = q_index_.size(), rows = Q.shape(0), nq = ref.size();
    if (rows && Q.shape(1) != n) throw nb::value_error("AnalyticBranches: Q of the wrong width");
    for (size_t k = 0; k < n; ++k)
      if (q_index_[k] + (continuous_[k] ? 1 : 0) >= Eigen::Index(nq))
        throw nb::value_error("AnalyticBranches: the reference is too short");
    constexpr double turn = 2.0 * M_PI;
    const double *q = ref.data(), *l = lo_.data(), *h = hi_.data();
    a_ref_.resize(n);
    S_.resize(rows * n);
    for (size_t k = 0; k < n; ++k) {
      const Eigen::Index i = q_index_[k];
      a_ref_[k] = continuous_[k] ? std::atan2(q[i + 1], q[i]) : q[i];
    }
    const auto angles = Q.view();
    bool outside = false;
    for (size_t r = 0; r < rows; ++r)
      for (size_t k = 0; k < n; ++k) {
        const double a = angles(r, k);
        const double v = std::nearbyint((a_ref_[k] - a) * (1.0 / turn)) * turn + a;
        S_[r * n + k] = v;
        outside = outside || v < l[k] || v > h[k];
      }
    kept_.clear();
    for (size_t r = 0; r < rows; ++r) {
      bool inside = true;
      for (size_t k = 0; k < n && outside; ++k) {
        double &v = S_[r * n + k];
        const double shift = turn * (std::max(std::ceil((l[k] - v) / turn), 0.0) -
                                     std::max(std::ceil((v - h[k]) / turn), 0.0));
        if (v < l[k] || v > h[k]) v = v + shift;
        if (std::abs(v - l[k]) < 1e-12) v = l[k];
        else if (std::abs(v - h[k]) < 1e-12) v = h[k];
        inside = inside && v >= l[k] && v <= h[k];
      }
      if (inside) kept_.push_back(r);
    }
    distance_.assign(rows, 0.0);
    for (size_t r : kept_)
      for (size_t k = 0; k < n; ++k) {
        const double d = S_[r * n + k] - a_ref_[k];
        distance_[r] += d * d;
      }
    std::stable_sort(kept_.begin(), kept_.end(),
                     [&](size_t a, size_t b) { return distance_[a] < distance_[b]; });
    double *out;
    nb::object result = new_array({kept_.size(), nq}, out);
    for (size_t j = 0; j < kept_.size(); ++j) {
      double *row = out + j * nq;
      std::copy(q, q + nq, row);
      for (size_t k = 0; k < n; ++k) {
        const double v = S_[kept_[j] * n + k];
        const Eigen::Index i = q_index_[k];
        if (continuous_[k]) row[i] = std::cos(v), row[i + 1] = std::sin(v);
        else row[i] = v;
      }
    }
    return result;
  }

 private:
  std::vector<Eigen::Index> q_index_;
  std::vector<int> continuous_;
  std::vector<double> lo_, hi_;
  std::vector<double> a_ref_, S_, distance_;  // scratch
  std::vector<size_t> kept_;
};

// One damped Gauss-Newton step of converged IK inside the joint box (IKSolver._step without
// collision rows or contacts, the same formulas): x minimising 1/2 x'(A'A + mu I)x + (A'b)'x
// subject to lower - q[q_of_v] <= x <= upper - q[q_of_v] (per velocity coordinate; +-INF
// where unbounded), A = sqrt(W) J, solved by daqp; None unless daqp's exitflag > 0.
class IKStep {
 public:
  IKStep(Values sqrt_w, std::vector<Eigen::Index> q_of_v, Values lower, Values upper,
         double primal_tol, double eps_prox)
      : sqrt_w_(Eigen::Map<const Eigen::VectorXd>(sqrt_w.data(), sqrt_w.size())),
        unit_(sqrt_w_.size() == 0 || (sqrt_w_.array() == 1.0).all()), q_of_v_(std::move(q_of_v)),
        lower_(Eigen::Map<const Eigen::VectorXd>(lower.data(), lower.size())),
        upper_(Eigen::Map<const Eigen::VectorXd>(upper.data(), upper.size())),
        daqp_(primal_tol, eps_prox), sense_(q_of_v_.size(), 0) {
    const size_t nv = q_of_v_.size();
    if (lower.size() != nv || upper.size() != nv)
      throw nb::value_error("IKStep: bounds of inconsistent sizes");
    for (Eigen::Index i : q_of_v_)
      if (i < 0) throw nb::value_error("IKStep: negative index");
    H_.resize(Eigen::Index(nv), Eigen::Index(nv));
    g_.resize(Eigen::Index(nv));
    lo_.resize(Eigen::Index(nv));
    hi_.resize(Eigen::Index(nv));
  }

  nb::object operator()(Values J, Values b, double mu, Values q) {
    const Eigen::Index nv = Eigen::Index(q_of_v_.size()), m = Eigen::Index(sqrt_w_.size());
    if (J.ndim() != 2 || J.shape(0) != size_t(m) || J.shape(1) != size_t(nv) ||
        b.size() != size_t(m))
      throw nb::value_error("IKStep: J or b of the wrong shape");
    for (Eigen::Index i : q_of_v_)
      if (i >= Eigen::Index(q.size())) throw nb::value_error("IKStep: q too short");
    const Eigen::Map<const RowMatrix> Jm(J.data(), m, nv);
    const Eigen::Map<const Eigen::VectorXd> bv(b.data(), m);
    if (unit_) {
      H_.noalias() = Jm.transpose() * Jm;
    } else {
      A_.noalias() = sqrt_w_.asDiagonal() * Jm;
      H_.noalias() = A_.transpose() * A_;
    }
    H_.diagonal().array() += mu;
    g_.noalias() = (unit_ ? Jm : A_).transpose() * bv;
    for (Eigen::Index v = 0; v < nv; ++v) {
      const double qv = q.data()[q_of_v_[size_t(v)]];
      lo_[v] = lower_[v] - qv;
      hi_[v] = upper_[v] - qv;
    }
    double *x;
    nb::object out = new_vector(size_t(nv), x);
    const int n = int(nv);
    const int flag = daqp_.solve(H_.data(), g_.data(), nullptr, hi_.data(), lo_.data(),
                                 sense_.data(), n, n, n, x);
    return flag > 0 ? out : nb::none();
  }

 private:
  Eigen::VectorXd sqrt_w_;
  bool unit_;
  std::vector<Eigen::Index> q_of_v_;
  Eigen::VectorXd lower_, upper_;
  Daqp daqp_;
  std::vector<int> sense_;
  RowMatrix A_, H_;  // (H symmetric: its row-major layout is daqp's)
  Eigen::VectorXd g_, lo_, hi_;
};

// The q converged IK returns (IKSolver._finish, the same operations, so the same numbers):
// each full-turn joint at its whole-turn representative nearest the reference (inside its
// range: the nearest inside when the nearest overall is not), each other limited joint
// clipped into its limits.
class IKFinish {
 public:
  IKFinish(std::vector<Eigen::Index> wrap, Values wrap_lower, Values wrap_upper,
           std::vector<Eigen::Index> box, Values box_lower, Values box_upper)
      : wrap_(std::move(wrap)), box_(std::move(box)),
        wrap_lower_(wrap_lower.data(), wrap_lower.data() + wrap_lower.size()),
        wrap_upper_(wrap_upper.data(), wrap_upper.data() + wrap_upper.size()),
        box_lower_(box_lower.data(), box_lower.data() + box_lower.size()),
        box_upper_(box_upper.data(), box_upper.data() + box_upper.size()) {
    if (wrap_lower_.size() != wrap_.size() || wrap_upper_.size() != wrap_.size() ||
        box_lower_.size() != box_.size() || box_upper_.size() != box_.size())
      throw nb::value_error("IKFinish: arrays of inconsistent sizes");
    for (const auto *index : {&wrap_, &box_})
      for (Eigen::Index i : *index)
        if (i < 0) throw nb::value_error("IKFinish: negative index");
  }

  nb::object operator()(Values q, Values ref) {
    const size_t nq = q.size();
    if (ref.size() != nq) throw nb::value_error("IKFinish: q and ref of different sizes");
    for (const auto *index : {&wrap_, &box_})
      for (Eigen::Index i : *index)
        if (i >= Eigen::Index(nq)) throw nb::value_error("IKFinish: index out of range");
    constexpr double turn = 2.0 * M_PI;
    double *out;
    nb::object result = new_vector(nq, out);
    std::copy(q.data(), q.data() + nq, out);
    for (size_t k = 0; k < wrap_.size(); ++k) {
      const Eigen::Index i = wrap_[k];
      const double lo = wrap_lower_[k], hi = wrap_upper_[k], r = ref.data()[i];
      double rest = std::fmod(out[i] - r + M_PI, turn);  // numpy's remainder: in [0, turn)
      if (rest != 0.0) {
        if (rest < 0.0) rest += turn;
      } else {
        rest = 0.0;
      }
      double w = r + rest - M_PI;
      w -= turn * std::max(std::ceil((w - hi) / turn), 0.0);
      w += turn * std::max(std::ceil((lo - w) / turn), 0.0);
      out[i] = std::min(std::max(w, lo), hi);
    }
    for (size_t k = 0; k < box_.size(); ++k) {
      const Eigen::Index i = box_[k];
      out[i] = std::min(std::max(out[i], box_lower_[k]), box_upper_[k]);
    }
    return result;
  }

 private:
  std::vector<Eigen::Index> wrap_, box_;
  std::vector<double> wrap_lower_, wrap_upper_, box_lower_, box_upper_;
};

// Runs a pass's independent per-pair Coal queries on `threads` threads: the caller and
// threads - 1 workers. Each takes one item at a time (pairs differ in cost), the caller
// from the front of the list, the workers from its back: a pair tends to stay on one core
// from tick to tick, its shapes in that core's cache (with both taking from the front, a
// query cost 1.4x more). The caller never waits for a worker to wake, only for the items a
// worker took to finish, so a late worker costs nothing. A worker spins for SPIN_SECONDS
// after its last item (a tick's passes follow each other closely), then sleeps until a run
// of WAKE_ITEMS items or more. Workers do not survive a fork: in a forked process the
// caller runs alone.
class PairPool {
 public:
  explicit PairPool(size_t threads) : owner_(getpid()) {
    try {
      for (size_t t = 1; t < threads; ++t) workers_.emplace_back([this] { work(); });
    } catch (...) {  // (a thread that cannot start: those started stop first)
      stop();
      throw;
    }
  }
  ~PairPool() {
    if (getpid() != owner_) {
      // A forked copy: the workers, the mutex and the condition variable are the parent's
      // (a worker asleep at the fork would wait on the condition variable forever, and
      // destroying it waits for that waiter): left as they are, on purpose.
      new std::vector<std::thread>(std::move(workers_));
      sync_.release();
      return;
    }
    stop();
  }
  PairPool(const PairPool &) = delete;
  PairPool &operator=(const PairPool &) = delete;

  size_t threads() const { return workers_.size() + 1; }
  // items the workers ran so far
  size_t worker_items() const { return worker_items_.load(std::memory_order_relaxed); }

  // job(i) for every i < n, spread over the threads; returns when all are done, rethrowing
  // an exception a job threw (on the caller alone: at the first; spread: when all are done,
  // the one caught first). The items must touch distinct state.
  template <class Job>
  void run(size_t n, const Job &job) {
    // (a sleeping worker is woken only for a run worth the wake-up: on the panda's 11
    // queries a pass, waking it cost more than it saved)
    if (n < 2 || workers_.empty() || n > INDEX || (n < WAKE_ITEMS && sleeping_.load() > 0) ||
        getpid() != owner_) {
      for (size_t i = 0; i < n; ++i) job(i);
      return;
    }
    context_ = &job;
    call_ = [](const void *context, size_t i) { (*static_cast<const Job *>(context))(i); };
    done_.store(0, std::memory_order_relaxed);
    error_ = nullptr;
    epoch_ = (epoch_ + 1) & EPOCH;
    const uint64_t c = word(epoch_, n);
    claim_.store(c);  // (sequentially consistent, as the load below: see work)
    if (sleeping_.load() > 0) {
      { std::lock_guard<std::mutex> lock(sync_->mutex); }  // (a worker checking the word
      sync_->wake.notify_all();                          // before sleeping has slept)
    }
    drain(c, false);
    while (done_.load(std::memory_order_acquire) < n) pause();
    if (error_) std::rethrow_exception(error_);
  }

 private:
  static constexpr uint64_t INDEX = (uint64_t(1) << 20) - 1, EPOCH = (uint64_t(1) << 24) - 1;
  static constexpr double SPIN_SECONDS = 2e-4;
  static constexpr size_t WAKE_ITEMS = 16;
  // the claim word: the run's epoch, its item count and the next item to take
  static uint64_t word(uint64_t epoch, uint64_t n) { return (epoch << 40) | (n << 20); }

  static void pause() {
#if defined(__x86_64__) || defined(__i386__)
    __builtin_ia32_pause();
#else
    std::this_thread::yield();
#endif
  }

  // takes and runs the items of the run whose claim word was c until none is left
  void drain(uint64_t c, bool worker) {
    const uint64_t epoch = c >> 40;
    while ((c >> 40) == epoch && (c & INDEX) < ((c >> 20) & INDEX)) {
      const uint64_t taken = worker ? c - (INDEX + 1) : c + 1;
      if (!claim_.compare_exchange_weak(c, taken, std::memory_order_acq_rel)) continue;
      if (worker) worker_items_.fetch_add(1, std::memory_order_relaxed);
      try {
        call_(context_, size_t(worker ? (taken >> 20) & INDEX : c & INDEX));
      } catch (...) {
        std::lock_guard<std::mutex> lock(sync_->mutex);
        if (!error_) error_ = std::current_exception();
      }
      done_.fetch_add(1, std::memory_order_release);
      c = claim_.load(std::memory_order_acquire);
    }
  }

  void work() {
    uint64_t seen = 0;  // the epoch last drained
    while (!stop_.load()) {
      const uint64_t c = claim_.load(std::memory_order_acquire);
      if ((c >> 40) != seen) {
        seen = c >> 40;
        drain(c, true);
        continue;
      }
      const double until = now() + SPIN_SECONDS;
      while ((claim_.load(std::memory_order_acquire) >> 40) == seen && now() < until) pause();
      if ((claim_.load(std::memory_order_acquire) >> 40) != seen) continue;
      // Sleep. Dekker's handshake with run: this thread counts itself asleep, then reads the
      // claim word; run writes it, then reads the count (both sequentially consistent): one
      // of them sees the other's write, so a run is never missed.
      std::unique_lock<std::mutex> lock(sync_->mutex);
      sleeping_.fetch_add(1);
      sync_->wake.wait(lock, [&] { return (claim_.load() >> 40) != seen || stop_.load(); });
      sleeping_.fetch_sub(1);
    }
  }

  void stop() {
    {
      std::lock_guard<std::mutex> lock(sync_->mutex);
      stop_.store(true);
      claim_.store(word(epoch_ + 1, 0));
    }
    sync_->wake.notify_all();
    for (std::thread &worker : workers_) worker.join();
  }

  const pid_t owner_;
  std::vector<std::thread> workers_;
  std::atomic<uint64_t> claim_{0};
  std::atomic<size_t> done_{0};
  std::atomic<int> sleeping_{0};
  std::atomic<bool> stop_{false};
  std::atomic<size_t> worker_items_{0};
  uint64_t epoch_ = 0;  // the caller's last run
  const void *context_ = nullptr;
  void (*call_)(const void *, size_t) = nullptr;
  std::exception_ptr error_;
  struct Sync {
    std::mutex mutex;
    std::condition_variable wake;
  };
  std::unique_ptr<Sync> sync_ = std::make_unique<Sync>();  // (a forked copy leaks it)
};

// The narrow phase of a CollisionScene and its distance rows (CollisionScene.distances and
// _assemble give the formulas): for each candidate pair of the broad phase that temporal
// coherence does not prove out of range (see operator()), Coal's distance; the pairs closer
// than `below`, with their witness
// points p_a, p_b, the unit normal n from a to b and the distance's Jacobian row
// n . (J_b(p_b) - J_a(p_a)), from the world joint Jacobians of the kinematics pass (data.J:
// n . v(p) = n . v_origin + (p x n) . omega) over the columns that move each joint.
class CollisionNarrow {
 public:
  // joint_a, joint_b: per pair of the geometry model, the joint carrying each geometry
  // broad: the scene's broad-phase manager (a pin.BroadPhaseManager_DynamicAABBTree-
  // CollisionManager on this geometry; None: `near` takes every pair as a candidate);
  // unbounded: the pairs it cannot see (a half-space's), candidates always
  // coherent: leave out the candidates proven out of range (see operator()); false: Coal's
  // margin test and distance for every candidate, as the Python path
  // every_pair (with coherent): `near` takes every pair as a candidate, temporal coherence
  // as its broad phase, unless a geometry moved further than `below` since the last call
  // threads: how many threads run a pass's Coal queries (PairPool; 1: the caller alone)
  CollisionNarrow(nb::object model, nb::object geometry, nb::object geometry_data,
                  std::vector<Eigen::Index> joint_a, std::vector<Eigen::Index> joint_b,
                  nb::object broad, std::vector<Eigen::Index> unbounded, bool coherent,
                  bool every_pair, size_t threads)
      : coherent_(coherent), every_pair_(every_pair && coherent),
        objects_{model, geometry, geometry_data, broad},
        model_(wrapped<Model>(model, "a pin.Model")),
        geometry_(wrapped<pinocchio::GeometryModel>(geometry, "a pin.GeometryModel")),
        gdata_(wrapped<pinocchio::GeometryData>(geometry_data, "a pin.GeometryData")),
        broad_(broad.is_none() ? nullptr : &wrapped<BroadPhase>(broad, "a pin.BroadPhaseManager_"
                                                                       "DynamicAABBTreeCollisionManager")),
        collect_(geometry_, gdata_), unbounded_(std::move(unbounded)),
        joint_a_(std::move(joint_a)), joint_b_(std::move(joint_b)), columns_(model_.njoints),
        pool_(std::max<size_t>(threads, 1)) {
    if (joint_a_.size() != geometry_.collisionPairs.size() || joint_b_.size() != joint_a_.size())
      throw nb::value_error("CollisionNarrow: one joint per side of every pair");
    if (broad_ != nullptr && (&broad_->getGeometryModel() != &geometry_ ||
                              &broad_->getGeometryData() != &gdata_))
      throw nb::value_error("CollisionNarrow: the broad phase is on another geometry");
    for (Eigen::Index k : unbounded_) checked_pair(k);
    for (const auto *joints : {&joint_a_, &joint_b_})
      for (Eigen::Index j : *joints)
        if (j < 0 || j >= Eigen::Index(model_.njoints))
          throw nb::value_error("CollisionNarrow: joint index out of range");
    for (pinocchio::JointIndex j = 1; j < pinocchio::JointIndex(model_.njoints); ++j)
      columns_[j] = joint_columns(model_, j);
    for (const pinocchio::GeometryObject &object : geometry_.geometryObjects)
      extent_.push_back(extent(*object.geometry));
    const size_t pairs = geometry_.collisionPairs.size();
    floor_.assign(pairs, -INFINITY);
    out_.assign(pairs, 0);
    kept_guess_.assign(pairs, 0);
    memo_.resize(pairs);
    for (const pinocchio::CollisionPair &ids : geometry_.collisionPairs)
      shapes_.push_back(
          geometry_.geometryObjects[ids.first].geometry->getObjectType() == coal::OT_GEOM &&
          geometry_.geometryObjects[ids.second].geometry->getObjectType() == coal::OT_GEOM);
    placed_.resize(pairs);
    odometer_at_.assign(pairs, 0.0);
  }

  // (pair, d, p_a, p_b, n, rows) of the candidates closer than `below`, at `data`'s kinematics
  // (geometry placements already updated): new arrays of K, K, K x 3 (three), K x nv.
  //
  // Temporal coherence: a pair's distance changes by no more than its two geometries' points
  // move (in the world, or either in the other's frame), and a point within r of a centre c
  // moves by at most |M c - M0 c| + r |R - R0| (see moved). A candidate whose last computed
  // distance, less that bound, is still at or above `below` is out of range without a Coal
  // call. A pair out of range when last computed gets Coal's margin test next (see scan);
  // otherwise, or when the test finds it within `below`, Coal's distance decides. A pair
  // found out of range gets its GJK warm start put back as it was, so the pairs in range get
  // the very numbers of the Python path (which tests the others with Coal's margin test,
  // leaving that warm start alone).
  nb::tuple operator()(nb::handle data_obj, const std::vector<Eigen::Index> &candidates,
                       double below) {
    checked_pairs(candidates.data(), candidates.size());
    advance();
    scan(wrapped<Data>(data_obj, "a pin.Data"), candidates, below, last_);
    return last_.arrays();
  }

  // CollisionScene.distances' whole pass at `data`'s kinematics: the geometry placements,
  // the candidates (every pair without a broad phase; else the broad phase's and the
  // unbounded pairs, in pair order), then operator() on them.
  nb::tuple near(nb::handle data_obj, double below) {
    near_into(wrapped<Data>(data_obj, "a pin.Data"), below, last_);
    return last_.arrays();
  }

  // Pairs within range, as near finds them: kept in the caller's buffers (no arrays).
  struct Found {
    std::vector<Eigen::Index> pair;
    std::vector<double> d, pa, pb, n, rows;  // K, K x 3 (three), K x nv, row-major
    size_t nv = 0;
    size_t size() const { return pair.size(); }
    // the entries in pair order (appended ones after a pass's)
    void sort_by_pair() {
      const size_t K = size();
      if (std::is_sorted(pair.begin(), pair.end())) return;
      std::vector<size_t> order(K);
      for (size_t i = 0; i < K; ++i) order[i] = i;
      std::sort(order.begin(), order.end(), [&](size_t i, size_t j) { return pair[i] < pair[j]; });
      const Found was = *this;
      for (size_t i = 0; i < K; ++i) {
        const size_t k = order[i];
        pair[i] = was.pair[k];
        d[i] = was.d[k];
        std::copy_n(&was.pa[3 * k], 3, &pa[3 * i]);
        std::copy_n(&was.pb[3 * k], 3, &pb[3 * i]);
        std::copy_n(&was.n[3 * k], 3, &n[3 * i]);
        std::copy_n(&was.rows[nv * k], nv, &rows[nv * i]);
      }
    }
    // (pair, d, p_a, p_b, n, rows) as new arrays
    nb::tuple arrays() const {
      const size_t K = size();
      Eigen::Index *pair_out;
      double *d_out, *pa_out, *pb_out, *n_out, *rows_out;
      nb::object pairs = new_array<Eigen::Index>({K}, pair_out), ds = new_array({K}, d_out),
                 pas = new_array({K, 3}, pa_out), pbs = new_array({K, 3}, pb_out),
                 ns = new_array({K, 3}, n_out), row_array = new_array({K, nv}, rows_out);
      std::copy(pair.begin(), pair.end(), pair_out);
      std::copy(d.begin(), d.end(), d_out);
      std::copy(pa.begin(), pa.end(), pa_out);
      std::copy(pb.begin(), pb.end(), pb_out);
      std::copy(n.begin(), n.end(), n_out);
      std::copy(rows.begin(), rows.end(), rows_out);
      return nb::make_tuple(pairs, ds, pas, pbs, ns, row_array);
    }
  };

  // A pair a pass left without its row (CollisionDamper), not proven out of range: a lower
  // bound of its distance there, and its geometries' placements then (to compute it later).
  struct Deferred {
    pinocchio::PairIndex pair;
    double lower;
    pinocchio::SE3 a, b;
  };
  // Which pairs a pass defers: those in range once before, at least `least` apart by their
  // coherence bound `lower`, whose row lets them close by allowed(lower) = slope (lower -
  // aim), at least what the last tick's step closed them by (closes_within). Whether the
  // new step closes them by more is checked after the solve.
  struct Deferral {
    double slope = 0, aim = 0, least = INFINITY;
    std::vector<Deferred> pairs;
    double allowed(double lower) const { return slope * (lower - aim); }
  };

  void near_into(const Data &data, double below, Found &out, Deferral *deferral = nullptr) {
    const double start = now();
    pinocchio::updateGeometryPlacements(model_, data, geometry_, gdata_);
    const double jump = advance();
    if (broad_ == nullptr || (every_pair_ && jump <= below)) {
      // every pair a candidate: temporal coherence is the broad phase
      candidates_.resize(geometry_.collisionPairs.size());
      for (size_t k = 0; k < candidates_.size(); ++k) candidates_[k] = Eigen::Index(k);
    } else {  // (in pair order, as the Python path takes them)
      broad_->update(false);
      collect_.init();
      broad_->collide(&collect_);
      candidates_.assign(collect_.pair_indexes.begin(), collect_.pair_indexes.end());
      candidates_.insert(candidates_.end(), unbounded_.begin(), unbounded_.end());
      std::sort(candidates_.begin(), candidates_.end());
      candidates_.erase(std::unique(candidates_.begin(), candidates_.end()), candidates_.end());
    }
    seconds_[0] += now() - start;
    scan(data, candidates_, below, out, deferral);
  }

  // seconds spent so far in: the placements and the broad phase (near), the narrow phase
  // (Coal's tests and distances), the distance rows
  const std::array<double, 3> &seconds() const { return seconds_; }

  // A new pass at the present geometry placements: each geometry's odometer (see scan) runs
  // on by how far it moved since the last pass (moved). Returns the most any moved (infinite
  // at the first pass): after a jump (converged IK's next start) coherence proves few pairs
  // out of range, and the broad phase is cheaper.
  double advance() {
    const size_t n = gdata_.oMg.size();
    double most = INFINITY;
    if (seen_.size() == n) {
      most = 0.0;
      for (size_t g = 0; g < n; ++g) {
        const double step = moved(gdata_.oMg[g], seen_[g], extent_[g]);
        // rounded up, so the sum bounds the moves however many passes it adds up (rounded
        // to nearest, a step below half an ulp of a large odometer would vanish)
        if (step != 0) odometer_[g] = std::nextafter(odometer_[g] + step, INFINITY);  // (NaN too)
        if (!std::isinf(extent_[g].radius)) most = std::max(most, step);
      }
    } else {
      odometer_.assign(n, 0.0);
    }
    seen_.assign(gdata_.oMg.begin(), gdata_.oMg.end());
    return most;
  }

  // what the last near or call found (its own buffers)
  const Found &last() const { return last_; }

  // operator()'s pass into `out` (see there)
  void scan(const Data &data, const std::vector<Eigen::Index> &candidates, double below,
            Found &out, Deferral *deferral = nullptr) {
    const double start = now();
    if (deferral != nullptr) deferral->pairs.clear();
    skipped_ = tested_ = 0;
    candidates_seen_ = candidates.size();
    checked_.clear();  // (a new pass: no trial placements of limit_step yet)
    queried_.clear();
    for (Eigen::Index k : candidates) {
      const pinocchio::PairIndex pair = checked_pair(k);
      if (coherent_) {
        const double lower = coherent_lower(pair, below);
        if (lower >= below) {
          ++skipped_;
          continue;
        }
        if (deferral != nullptr && defers(pair, lower, *deferral)) continue;
      }
      queried_.push_back(pair);
    }
    outcome_.resize(queried_.size());
    pool_.run(queried_.size(), [&](size_t i) { outcome_[i] = query(queried_[i], below); });
    found_.clear();
    for (size_t i = 0; i < queried_.size(); ++i) {
      if (outcome_[i] == FOUND) found_.push_back(queried_[i]);
      tested_ += outcome_[i] == TESTED;
    }
    const double rows_start = now();
    seconds_[1] += rows_start - start;
    const size_t K = found_.size(), nv = size_t(model_.nv);
    out.pair.assign(found_.begin(), found_.end());
    out.nv = nv;
    out.d.resize(K);
    out.pa.resize(3 * K);
    out.pb.resize(3 * K);
    out.n.resize(3 * K);
    out.rows.assign(K * nv, 0.0);
    for (size_t i = 0; i < K; ++i) {
      const coal::DistanceResult &r = gdata_.distanceResults[found_[i]];
      out.d[i] = r.min_distance;
      Eigen::Map<Eigen::Vector3d>(&out.pa[3 * i]) = r.nearest_points[0];
      Eigen::Map<Eigen::Vector3d>(&out.pb[3 * i]) = r.nearest_points[1];
      Eigen::Map<Eigen::Vector3d>(&out.n[3 * i]) = r.normal;
      add_rows(&out.rows[i * nv], data.J, found_[i]);
    }
    seconds_[2] += now() - rows_start;
  }

  // Each joint's spatial velocity (world frame, at the origin) under the step dq, J the
  // joint Jacobians (Data.J): what closes_within reads, after the solve that found dq and,
  // at the next pass, as what its deferral expects of the next step.
  void joint_motions(const Data::Matrix6x &J, const double *dq) {
    joint_motion_.resize(model_.njoints);
    joint_motion_[0].setZero();
    const Eigen::Map<const Eigen::VectorXd> v(dq, model_.nv);
    for (pinocchio::JointIndex j = 1; j < pinocchio::JointIndex(model_.njoints); ++j) {
      const int at = model_.idx_vs[j], n = model_.nvs[j];
      joint_motion_[j] = joint_motion_[model_.parents[j]] + J.middleCols(at, n) * v.segment(at, n);
    }
  }
  // Whether, to first order, the step of joint_motions closes a deferred pair by at most
  // `most` (its row's n . (v_b(p_b) - v_a(p_a)) >= -most, the witness points unknown): when
  // no point of one geometry moves by more relative to the other (where p_b - p_a = d n,
  // the row is n . (v_b - v_a)(p_b), and as well at p_a: the motion the two share, a
  // base's, drops out), or no point of either moves by more than its share.
  bool closes_within(const Deferred &p, double most) const {
    const pinocchio::CollisionPair &ids = geometry_.collisionPairs[p.pair];
    const Eigen::Matrix<double, 6, 1> &Va = joint_motion_[joint_a_[p.pair]],
                                      &Vb = joint_motion_[joint_b_[p.pair]];
    const Eigen::Matrix<double, 6, 1> relative = Vb - Va;
    const Extent &ea = extent_[ids.first], &eb = extent_[ids.second];
    const Eigen::Vector3d cb = p.b.act(eb.centre);
    if (point_speed(relative, cb, eb.radius) <= most) return true;
    const Eigen::Vector3d ca = p.a.act(ea.centre);
    return point_speed(relative, ca, ea.radius) <= most ||
           point_speed(Va, ca, ea.radius) + point_speed(Vb, cb, eb.radius) <= most;
  }

  // A deferred pair's distance at its placements (the present ones put back after); when
  // below `below`, its entry (rows from J) appended to out. Whether it was.
  bool resolve(const Deferred &p, const Data::Matrix6x &J, double below, Found &out) {
    const pinocchio::CollisionPair &ids = geometry_.collisionPairs[p.pair];
    const pinocchio::SE3 a = gdata_.oMg[ids.first], b = gdata_.oMg[ids.second];
    gdata_.oMg[ids.first] = p.a;
    gdata_.oMg[ids.second] = p.b;
    const double d = distance(p.pair, below);
    gdata_.oMg[ids.first] = a;
    gdata_.oMg[ids.second] = b;
    if (!(d < below)) return false;
    const coal::DistanceResult &r = gdata_.distanceResults[p.pair];
    const size_t nv = size_t(model_.nv);
    out.nv = nv;
    out.pair.push_back(Eigen::Index(p.pair));
    out.d.push_back(r.min_distance);
    for (int i = 0; i < 3; ++i) {
      out.pa.push_back(r.nearest_points[0][i]);
      out.pb.push_back(r.nearest_points[1][i]);
      out.n.push_back(r.normal[i]);
    }
    out.rows.resize(out.rows.size() + nv, 0.0);
    add_rows(&out.rows[out.rows.size() - nv], J, p.pair);
    return true;
  }

  // whether the last limit checked one of these pairs
  bool checked_any(const std::vector<Deferred> &pairs) const {
    for (const Deferred &p : pairs)
      if (std::find(checked_.begin(), checked_.end(), Eigen::Index(p.pair)) != checked_.end())
        return true;
    return false;
  }
  // the geometry placements put back at q after a limit
  void put_back() { gdata_.oMg = at_q_; }

  // What a pass's Coal queries found of a pair not proven out of range (it touches only the
  // pair's own results and coherence state, so pairs run in parallel)
  enum Outcome : char { OUT, TESTED, FOUND };
  Outcome query(pinocchio::PairIndex pair, double below) {
    if (!coherent_)  // the Python path's calls: Coal's margin test, then its distance
      return pinocchio::computeCollision(geometry_, gdata_, pair) && distance(pair, below) < below
                 ? FOUND
                 : OUT;
    const pinocchio::CollisionPair &ids = geometry_.collisionPairs[pair];
    const Placed now_placed{gdata_.oMg[ids.first], gdata_.oMg[ids.second]};
    const double odometers = odometer_[ids.first] + odometer_[ids.second];
    // Out of range when last seen: Coal's margin test first (the Python path's), a third of
    // a distance's cost. When it finds the pair out of range again, the distance is at
    // least the margin, and at least Coal's lower bound of it: between two shapes (hulls,
    // primitives) GJK's, the margin taken off; on a mesh the least of its bounding
    // volumes' (the margin not taken off) and its triangles' (taken off).
    const double margin = gdata_.collisionRequests[pair].security_margin;
    Outcome outcome = TESTED;
    if (out_[pair] && margin >= below && !pinocchio::computeCollision(geometry_, gdata_, pair)) {
      double bound = gdata_.collisionResults[pair].distance_lower_bound;
      if (shapes_[pair]) bound += margin;
      floor_[pair] = (std::isfinite(bound) && bound < 1e300 ? std::max(bound, margin) : margin) -
                     COHERENCE_SLACK;
    } else {
      const double d = distance(pair, below);
      out_[pair] = d >= below;
      outcome = d < below ? FOUND : OUT;
      floor_[pair] = d - COHERENCE_SLACK;
    }
    placed_[pair] = now_placed;
    odometer_at_[pair] = odometers;
    return outcome;
  }

  // Temporal coherence's lower bound of the pair's distance at the present placements: its
  // floor less how far its geometries moved since it was placed, first by the odometers
  // (the sum of its geometries' moves pass by pass bounds their move since, by the triangle
  // inequality: one subtraction) when that proves `level`, else by the placements
  // themselves (moved_apart, tighter). When the placements prove `level`, they become the
  // pair's reference, its floor that bound, so that the next passes' odometer test does.
  double coherent_lower(pinocchio::PairIndex pair, double level) {
    const pinocchio::CollisionPair &ids = geometry_.collisionPairs[pair];
    const double odometers = odometer_[ids.first] + odometer_[ids.second];
    const double travel = odometers - odometer_at_[pair];
    if (travel <= floor_[pair] - level) return floor_[pair] - travel;
    const pinocchio::SE3 &Ma = gdata_.oMg[ids.first], &Mb = gdata_.oMg[ids.second];
    const Extent &ea = extent_[ids.first], &eb = extent_[ids.second];
    const Placed &last = placed_[pair];
    const double lower =
        floor_[pair] - std::min(travel, moved_apart(Ma, Mb, last, ea, eb,
                                                    moved(Ma, last.a, ea) + moved(Mb, last.b, eb),
                                                    floor_[pair] - level));
    if (lower >= level) {
      floor_[pair] = lower;
      placed_[pair] = Placed{gdata_.oMg[ids.first], gdata_.oMg[ids.second]};
      odometer_at_[pair] = odometers;
    }
    return lower;
  }

  size_t pair_count() const { return joint_a_.size(); }
  size_t skipped() const { return skipped_; }
  size_t reused() const { return reused_.load(); }
  size_t threads() const { return pool_.threads(); }
  size_t worker_queries() const { return pool_.worker_items(); }
  size_t tested() const { return tested_; }
  size_t candidates() const { return candidates_seen_; }
  // pairs the last limit_step checked (0: it left the geometry placements as they were)
  size_t checked() const { return checked_.size(); }
  // of which those beyond the near ones (pairs its step may have brought below the floor)
  size_t at_risk() const { return at_risk_; }

  // The signed distance of each pair (indices of the geometry model's pairs), whatever it is,
  // at `data`'s kinematics: the geometry placements updated first. A new array.
  nb::object pair_distances(nb::handle data_obj, std::vector<Eigen::Index> pairs) {
    const Data &data = wrapped<Data>(data_obj, "a pin.Data");
    pinocchio::updateGeometryPlacements(model_, data, geometry_, gdata_);
    double *out;
    nb::object result = new_vector(pairs.size(), out);
    for (size_t i = 0; i < pairs.size(); ++i)
      out[i] = distance(checked_pair(pairs[i]));
    return result;
  }

  // CollisionAvoidance.limit_step's rule (which see) in one call, over the pairs (indices) at
  // distances d at q, every other pair at least `beyond` apart there: those below `near` are
  // checked, each against its floor min(d, floor), and so is any other pair the step may
  // bring below `floor` (see add_at_risk). The fraction f of the step dq from q such that
  // q (+) f dq keeps each checked pair above its floor: 1 when the full step does (or none is
  // checked), else the fraction at which the worst pair's interpolated distance meets its
  // floor, less a tenth, if that holds, else the first of its halves that does (up to
  // SHORTER_STEPS of them), else 0. The trial configurations' kinematics go into
  // the kernel's own Data; the geometry placements are left at the last trial when a pair was
  // checked, as pair_distances leaves them (Coal's results too, for the pairs the trial
  // computed: one that provably holds is not computed), else put back as they were.
  double limit_step(Values q, Values dq, Indices all_pairs, Values d, double near,
                    double floor, double beyond) {
    if (q.size() != size_t(model_.nq) || dq.size() != size_t(model_.nv) ||
        d.size() != all_pairs.size())
      throw nb::value_error("CollisionNarrow.limit_step: arrays of inconsistent sizes");
    checked_pairs(all_pairs.data(), all_pairs.size());
    return limit(q.data(), dq.data(), all_pairs.data(), d.data(), d.size(), near, floor,
                 beyond);
  }

  // limit_step on raw values: q (nq), dq (nv), `count` pairs (valid indices) and distances
  double limit(const double *q, const double *dq, const Eigen::Index *all_pairs,
               const double *d, size_t count, double near, double floor, double beyond) {
    checked_.clear();
    start_.clear();
    floor_at_.clear();
    at_risk_ = 0;
    for (size_t i = 0; i < count; ++i)
      if (d[i] < near) {
        checked_.push_back(all_pairs[i]);
        start_.push_back(d[i]);
        floor_at_.push_back(std::min(d[i], floor));
      }
    const Given given{all_pairs, d, count, near, floor, beyond};
    at_q_ = gdata_.oMg;  // (the trials move them)
    place_trial(q, dq, 1.0);
    add_at_risk(given);
    const size_t n = checked_.size();
    if (n == 0) {
      gdata_.oMg = at_q_;  // no trial left in them
      return 1.0;
    }
    query_checked();
    bool holds = true;
    double fraction = INFINITY;
    for (size_t i = 0; i < n; ++i) {
      const double d0 = start_[i], low = floor_at_[i];
      if (!(end_[i] >= low)) holds = false;
      if (end_[i] < low) fraction = std::min(fraction, (d0 - low) / (d0 - end_[i]));
    }
    if (holds) return 1.0;
    fraction = 0.9 * fraction;  // (no falling pair, only NaN distances: infinity, refused below)
    // Along a long step the distance can be far from linear (a leg swung through the base
    // early in it): then halves of that fraction, a few (else the same step, refused at
    // every tick, would hold the robot still out of the rows' range)
    for (int halvings = 0; halvings <= SHORTER_STEPS && fraction > 0 && std::isfinite(fraction);
         ++halvings, fraction *= 0.5) {
      place_trial(q, dq, fraction);
      add_at_risk(given);  // (the pairs at risk on this shorter step, besides those above)
      query_checked();
      bool all = true;
      for (size_t i = 0; i < checked_.size() && all; ++i) all = end_[i] >= floor_at_[i];
      if (all) return fraction;
    }
    return 0.0;
  }

  // how many times limit_step halves a shortened step that still fails (CollisionAvoidance.
  // SHORTER_STEPS, the same)
  static constexpr int SHORTER_STEPS = 6;

 private:
  // what limit was given: the pairs (count) at distances d at q, the others at least `beyond`
  // apart, the near band and the floor
  struct Given {
    const Eigen::Index *pairs;
    const double *d;
    size_t count;
    double near, floor, beyond;
  };

  // the geometry placements at q (+) fraction dq (its kinematics in trial_)
  void place_trial(const double *q, const double *dq, double fraction) {
    const Eigen::Map<const Eigen::VectorXd> q0(q, model_.nq), v(dq, model_.nv);
    trial_q_.resize(model_.nq);
    if (fraction == 1.0)
      pinocchio::integrate(model_, q0, v, trial_q_);
    else
      pinocchio::integrate(model_, q0, (fraction * v).eval(), trial_q_);
    pinocchio::forwardKinematics(model_, *trial_, trial_q_);
    pinocchio::updateGeometryPlacements(model_, *trial_, geometry_, gdata_);
  }

  // The pairs not yet checked that the step to the present (trial) placements may bring
  // below the floor, checked too: a pair's distance at q (d when given, else at least
  // `beyond`) falls by no more than its geometries moved from their placements at q
  // (moved_less). The damper's rows bound only the pairs within range at q, and only to first
  // order: a long step (a low rate, large velocity limits, a free base near an obstacle) can
  // carry a pair from out of range to inside d_s within one tick. Most steps move no
  // geometry by half the room of the nearest pair not checked: then none is at risk; most
  // others, none by half the room of the pairs out of range: then only given ones can be.
  void add_at_risk(const Given &given) {
    const size_t geometries = at_q_.size(), pairs = geometry_.collisionPairs.size();
    motion_.resize(geometries);
    double largest = 0.0;
    for (size_t g = 0; g < geometries; ++g) {
      motion_[g] = moved(gdata_.oMg[g], at_q_[g], extent_[g]);
      if (!(motion_[g] <= largest)) largest = motion_[g];  // (NaN: largest)
    }
    if (std::min(given.near, given.beyond) - 2.0 * largest >= given.floor) return;
    in_check_.assign(pairs, 0);
    for (Eigen::Index k : checked_) in_check_[k] = 1;
    const auto consider = [&](pinocchio::PairIndex k, double d0) {
      const pinocchio::CollisionPair &ids = geometry_.collisionPairs[k];
      const double room = d0 - given.floor;
      if (in_check_[k] || moved_less(gdata_.oMg[ids.first], gdata_.oMg[ids.second],
                                     Placed{at_q_[ids.first], at_q_[ids.second]},
                                     extent_[ids.first], extent_[ids.second], room,
                                     motion_[ids.first] + motion_[ids.second]))
        return;
      checked_.push_back(Eigen::Index(k));
      start_.push_back(d0);
      floor_at_.push_back(std::min(d0, given.floor));
      in_check_[k] = 1;
      ++at_risk_;
    };
    for (size_t i = 0; i < given.count; ++i)
      consider(pinocchio::PairIndex(given.pairs[i]), given.d[i]);
    if (given.beyond - 2.0 * largest >= given.floor) return;
    for (size_t i = 0; i < given.count; ++i) in_check_[given.pairs[i]] = 1;  // (done above)
    for (pinocchio::PairIndex k = 0; k < pairs; ++k) consider(k, given.beyond);
  }

  // end_ = each checked pair's distance at the present (trial) placements; a pair that
  // cannot have moved down to its floor holds without Coal (see operator())
  void query_checked() {
    const size_t n = checked_.size();
    end_.resize(n);
    queried_.clear();
    for (size_t i = 0; i < n; ++i) {
      end_[i] = INFINITY;
      if (!(coherent_ && stays_above(pinocchio::PairIndex(checked_[i]), floor_at_[i])))
        queried_.push_back(i);
    }
    pool_.run(queried_.size(), [&](size_t j) {
      const size_t i = queried_[j];
      end_[i] = distance(pinocchio::PairIndex(checked_[i]));
    });
  }

  // Coal's distance of a pair at the present placements. Its GJK warm start changes once:
  // the first time the pair is found below `keep` (within range) it keeps the guess that
  // computation ended with; every other computation puts it back (a trial placement's
  // too). So once a pair has been in range its distance and witness points are a function
  // of its placements alone, whichever passes computed it since: a deferred pair computed
  // late gets the numbers of a pass without deferral, the Python path's (its _narrow).
  //
  // Coal's result is a function of the two placements and the warm start it starts from:
  // when both are, bit for bit, those of the pair's last computation, that computation's
  // result is taken (Memo). A pass at the q the step check tried last (the step it let the
  // robot take) finds so the distances that check computed there.
  double distance(pinocchio::PairIndex pair, double keep = -INFINITY) {
    coal::DistanceRequest &request = gdata_.distanceRequests[pair];
    const coal::Vec3s guess = request.cached_gjk_guess;
    const coal::support_func_guess_t support_guess = request.cached_support_func_guess;
    const pinocchio::CollisionPair &ids = geometry_.collisionPairs[pair];
    const pinocchio::SE3 &Ma = gdata_.oMg[ids.first], &Mb = gdata_.oMg[ids.second];
    Memo &memo = memo_[pair];
    coal::DistanceResult &result = gdata_.distanceResults[pair];
    if (memo.valid && memo.guess == guess && memo.support_guess == support_guess &&
        memo.a == Ma && memo.b == Mb) {
      result = memo.result;
      reused_.fetch_add(1, std::memory_order_relaxed);
    } else {
      pinocchio::computeDistance(geometry_, gdata_, pair);
      memo = Memo{true, Ma, Mb, guess, support_guess, request.cached_gjk_guess,
                  request.cached_support_func_guess, result};
    }
    const double d = result.min_distance;
    if (d < keep && !kept_guess_[pair]) {
      kept_guess_[pair] = 1;
      request.cached_gjk_guess = memo.guess_after;
      request.cached_support_func_guess = memo.support_guess_after;
    } else {
      request.cached_gjk_guess = guess;
      request.cached_support_func_guess = support_guess;
    }
    return d;
  }

  pinocchio::PairIndex checked_pair(Eigen::Index k) const {
    if (k < 0 || k >= Eigen::Index(geometry_.collisionPairs.size()))
      throw nb::value_error("CollisionNarrow: pair index out of range");
    return pinocchio::PairIndex(k);
  }

  // pair indices given from Python: each valid, none twice (their queries run in parallel)
  void checked_pairs(const Eigen::Index *pairs, size_t n) const {
    for (size_t i = 0; i < n; ++i) checked_pair(pairs[i]);
    if (std::adjacent_find(pairs, pairs + n, std::greater_equal<Eigen::Index>()) == pairs + n)
      return;  // (increasing, as a pass gives them)
    std::vector<Eigen::Index> sorted(pairs, pairs + n);
    std::sort(sorted.begin(), sorted.end());
    if (std::adjacent_find(sorted.begin(), sorted.end()) != sorted.end())
      throw nb::value_error("CollisionNarrow: a pair given twice");
  }

  // row += sign n . v(p) over the columns that move `joint` (the universe: none)
  void add_row(double *row, const Data::Matrix6x &J, Eigen::Index joint, const Eigen::Vector3d &p,
               const Eigen::Vector3d &n, double sign) const {
    Eigen::Matrix<double, 6, 1> w;
    w << n, p.cross(n);
    for (Eigen::Index c : columns_[joint]) row[c] += sign * w.dot(J.col(c));
  }
  // a pair's distance row from Coal's last result for it: n . (v_b(p_b) - v_a(p_a))
  void add_rows(double *row, const Data::Matrix6x &J, pinocchio::PairIndex pair) const {
    const coal::DistanceResult &r = gdata_.distanceResults[pair];
    add_row(row, J, joint_b_[pair], r.nearest_points[1], r.normal, 1.0);
    add_row(row, J, joint_a_[pair], r.nearest_points[0], r.normal, -1.0);
  }

  // Whether a pass defers the pair at least `lower` apart (Deferral), then recorded there.
  bool defers(pinocchio::PairIndex pair, double lower, Deferral &deferral) {
    // (a pair not yet in range would keep its warm start when computed late: not deferred)
    if (!(lower >= deferral.least) || !kept_guess_[pair] ||
        joint_motion_.size() != size_t(model_.njoints))
      return false;
    const pinocchio::CollisionPair &ids = geometry_.collisionPairs[pair];
    const Deferred p{pair, lower, gdata_.oMg[ids.first], gdata_.oMg[ids.second]};
    // (one the new step closes by more is computed after the solve: on TALOS's hands driven
    // through each other 40.4 Coal distances a tick are computed so, against 45.3 when the
    // last step had to close a pair by at most half its allowance)
    if (!closes_within(p, deferral.allowed(lower))) return false;
    deferral.pairs.push_back(p);
    return true;
  }

  // under the spatial velocity V (world frame, at the origin), how fast any point within r
  // of c moves, at most: |v + w x c| + |w| r
  static double point_speed(const Eigen::Matrix<double, 6, 1> &V, const Eigen::Vector3d &c,
                            double r) {
    const Eigen::Vector3d w = V.tail<3>();
    const double turn = w.norm();
    return (V.head<3>() + w.cross(c)).norm() + (turn == 0 ? 0.0 : turn * r);
  }

  struct Placed {  // a pair's geometry placements when its distance was last computed
    pinocchio::SE3 a = pinocchio::SE3::Identity(), b = pinocchio::SE3::Identity();
  };
  struct Extent {  // a geometry's points lie within `radius` of `centre` (its own frame)
    Eigen::Vector3d centre;
    double radius;  // infinite for a half-space
  };

  // The ball around the centre of the geometry's local AABB holding its vertices (a convex
  // hull's or a mesh's), a sphere itself, else the AABB's corners.
  static Extent extent(coal::CollisionGeometry &geometry) {
    geometry.computeLocalAABB();
    const coal::AABB &box = geometry.aabb_local;
    const Eigen::Vector3d centre = 0.5 * (box.min_ + box.max_);
    if (!centre.allFinite()) return {Eigen::Vector3d::Zero(), INFINITY};
    const std::vector<coal::Vec3s> *points = nullptr;
    if (const auto *convex = dynamic_cast<const coal::ConvexBase *>(&geometry))
      points = convex->points.get();
    else if (const auto *mesh = dynamic_cast<const coal::BVHModelBase *>(&geometry))
      points = mesh->vertices.get();
    else if (const auto *sphere = dynamic_cast<const coal::Sphere *>(&geometry))
      return {Eigen::Vector3d::Zero(), sphere->radius};
    if (points == nullptr || points->empty()) return {centre, (box.max_ - centre).norm()};
    double radius = 0.0;
    for (const coal::Vec3s &p : *points) radius = std::max(radius, (p - centre).norm());
    return {centre, radius};
  }

  // ||R - R0|| (spectral norm: 2 sin(theta / 2) for the angle theta between them), which
  // bounds how far a point at unit distance from the centre of rotation moves: the
  // Frobenius norm over sqrt(2), exact for a rotation. (Not sqrt(3 - tr(R^T R0)), the same
  // in exact arithmetic: its cancellation reads rotations below ~3e-8 rad as 0, and the
  // odometers add up such steps.)
  static double turned(const Eigen::Matrix3d &R, const Eigen::Matrix3d &R0) {
    return (R - R0).norm() * M_SQRT1_2;
  }

  // how far any point of a geometry (extent e) moved from M0 to M: its centre's move plus its
  // radius times the rotation's (a half-space: 0 when it stayed exactly in place, else
  // infinity)
  static double moved(const pinocchio::SE3 &M, const pinocchio::SE3 &M0, const Extent &e) {
    if (std::isinf(e.radius)) return M.isEqual(M0) ? 0.0 : INFINITY;
    return (M.act(e.centre) - M0.act(e.centre)).norm() + e.radius * turned(M.rotation(), M0.rotation());
  }

  // Whether the pair's distance at the present placements is provably at least `level`:
  // its floor when last computed, less how far its geometries moved since (moved_less).
  bool stays_above(pinocchio::PairIndex pair, double level) const {
    const pinocchio::CollisionPair &ids = geometry_.collisionPairs[pair];
    return floor_[pair] >= level &&
           moved_less(gdata_.oMg[ids.first], gdata_.oMg[ids.second], placed_[pair],
                      extent_[ids.first], extent_[ids.second], floor_[pair] - level);
  }

  // How much the distance of a pair placed at Ma, Mb (extents ea, eb) may have changed since
  // `last`, at most: no more than both geometries moved in the world (`world`, the sum of
  // their moved), nor than either moved in the other's frame (what the distance depends on:
  // less when both ride one moving body). The relative placements only while the bound so
  // far is above `enough`.
  static double moved_apart(const pinocchio::SE3 &Ma, const pinocchio::SE3 &Mb,
                            const Placed &last, const Extent &ea, const Extent &eb,
                            double world, double enough) {
    if (world <= enough) return world;
    const double b_from_a = moved(Ma.actInv(Mb), last.a.actInv(last.b), eb);
    if (b_from_a <= enough) return b_from_a;
    const double a_from_b = moved(Mb.actInv(Ma), last.b.actInv(last.a), ea);
    if (a_from_b <= enough) return a_from_b;
    return std::min({world, b_from_a, a_from_b});
  }
  // whether that change is at most `room`
  static bool moved_less(const pinocchio::SE3 &Ma, const pinocchio::SE3 &Mb, const Placed &last,
                         const Extent &ea, const Extent &eb, double room, double world) {
    return moved_apart(Ma, Mb, last, ea, eb, world, room) <= room;
  }
  static bool moved_less(const pinocchio::SE3 &Ma, const pinocchio::SE3 &Mb, const Placed &last,
                         const Extent &ea, const Extent &eb, double room) {
    return moved_less(Ma, Mb, last, ea, eb, room, moved(Ma, last.a, ea) + moved(Mb, last.b, eb));
  }
  // m: a computed distance may be this much above the true one (GJK's tolerance, 1e-6 by
  // default, with room)
  static constexpr double COHERENCE_SLACK = 1e-5;

  using BroadPhase = pinocchio::BroadPhaseManagerTpl<coal::DynamicAABBTreeCollisionManager>;

  bool coherent_, every_pair_;
  nb::object objects_[4];  // model, geometry, geometry data, broad phase: kept alive
  const Model &model_;
  const pinocchio::GeometryModel &geometry_;
  pinocchio::GeometryData &gdata_;
  BroadPhase *broad_;
  pinocchio::CollisionCallBackCollect collect_;  // the broad phase's candidates
  std::vector<Eigen::Index> unbounded_, candidates_;
  std::vector<Eigen::Index> checked_;     // limit_step's checked pairs,
  std::vector<double> start_, floor_at_;  // their distances at q and their floors
  std::vector<Eigen::Index> joint_a_, joint_b_;
  std::vector<std::vector<Eigen::Index>> columns_;  // per joint: the velocity columns moving it
  std::vector<pinocchio::PairIndex> found_;         // scratch
  std::vector<size_t> queried_;                     // scratch: a pass's pairs for Coal
  std::vector<Outcome> outcome_;                    // scratch: what their queries found
  std::vector<Extent> extent_;  // per geometry
  std::vector<double> floor_;   // per pair: a lower bound of its distance at placed_ (m)
  std::vector<char> out_;       // per pair: out of range when last computed
  std::vector<char> kept_guess_;  // per pair: its GJK warm start kept (see distance)
  // per pair: its last distance computation, from what it started (see distance)
  struct Memo {
    bool valid = false;
    pinocchio::SE3 a, b;  // the placements
    coal::Vec3s guess;    // the warm start
    coal::support_func_guess_t support_guess;
    coal::Vec3s guess_after;  // the warm start it ended with
    coal::support_func_guess_t support_guess_after;
    coal::DistanceResult result;
  };
  std::vector<Memo> memo_;
  std::atomic<size_t> reused_{0};  // distances taken from memo_ so far
  std::vector<char> shapes_;    // per pair: both geometries shapes (no mesh, height field, octree)
  std::vector<Placed> placed_;  // per pair
  std::vector<pinocchio::SE3> seen_;  // per geometry: its placement at the last pass
  std::vector<double> odometer_;      // per geometry: the sum of its moves pass by pass (m)
  std::vector<double> odometer_at_;   // per pair: its geometries' odometers at placed_
  std::vector<Eigen::Matrix<double, 6, 1>> joint_motion_;  // per joint (joint_motions)
  size_t skipped_ = 0;          // candidates of the last call left out by coherence, ...
  size_t tested_ = 0;           // ... by Coal's margin test alone
  size_t candidates_seen_ = 0;  // the last call's candidates
  std::unique_ptr<Data> trial_ = std::make_unique<Data>(model_);  // limit_step's kinematics
  Eigen::VectorXd trial_q_;
  std::vector<double> end_;  // limit_step's distances at the trial configuration
  decltype(pinocchio::GeometryData::oMg) at_q_;  // limit_step's geometry placements at q
  std::vector<double> motion_;        // ... how far each geometry moved from there to a trial
  std::vector<char> in_check_;        // ... per pair: whether it is checked
  size_t at_risk_ = 0;                // ... how many pairs it checked beyond the near ones
  Found last_;               // what the last near or call found
  std::array<double, 3> seconds_{};
  PairPool pool_;  // (last: its workers stop first)
};

// CollisionAvoidance.rows' lower bound (wbik/constraints/collision.py, damper_lower, gives
// the formula) of a pair at distance d closing by itself at `approach`:
// dt (approach - gain (d - aim) / (influence - aim)), aim the pair's.
inline double damper_at(double d, double approach, double dt, double gain, double aim,
                        double influence) {
  return dt * (approach - gain * (d - aim) / (influence - aim));
}

// damper_at over arrays (an aim per pair), a new array
nb::object damper_lower(Values d, Values approach, double dt, double gain, Values aim,
                        double influence) {
  const size_t n = d.size();
  if (approach.size() != n || aim.size() != n)
    throw nb::value_error("damper_lower: arrays of inconsistent sizes");
  double *out;
  nb::object result = new_vector(n, out);
  for (size_t i = 0; i < n; ++i)
    out[i] = damper_at(d.data()[i], approach.data()[i], dt, gain, aim.data()[i], influence);
  return result;
}

// A CollisionAvoidance's rows as the kernel writes them itself (StackKernel.step_collisions,
// for a scene whose obstacles stand still: no approach): the pairs within the influence
// distance from the scene's narrow phase, their distance rows, the damper's lower bounds,
// no upper bound (NO_BOUND), each row keyed by its pair (slot 2^32 + pair, as
// ConstraintRows.keys); then limit_step's rule on the step, with the near band (d_s: the
// pairs inside it always checked) and the floor.
class CollisionDamper {
 public:
  // aim: the rows' (the largest pair's aim); aims: each pair's (CollisionAvoidance.aims)
  CollisionDamper(nb::object narrow, int64_t slot, double gain, double aim,
                  std::vector<double> aims, double influence, double near, double floor)
      : narrow_obj_(narrow), narrow_(nb::cast<CollisionNarrow &>(narrow)), slot_(slot),
        gain_(gain), aim_(aim), influence_(influence), near_(near), floor_(floor),
        aims_(std::move(aims)) {
    if (slot < 0 || !(influence > aim) || aims_.size() != narrow_.pair_count())
      throw nb::value_error("CollisionDamper: bad parameters");
    for (const double a : aims_)
      if (!(a <= aim)) throw nb::value_error("CollisionDamper: a pair's aim above the rows'");
  }

  // This tick's rows at `data`'s kinematics: from a new narrow pass (fresh), or from the
  // scene's last one (at this very configuration). A new pass defers the rows that cannot
  // bind a step like the last tick's (Deferral); whether the step found might is checked
  // after the solve (resolve_closing).
  void write(const Data &data, double dt, bool fresh) {
    dt_ = dt;
    deferral_.pairs.clear();
    if (fresh) {
      deferral_.slope = dt * gain_ / (influence_ - aim_);
      deferral_.aim = aim_;
      deferral_.least = std::max(near_, aim_);  // (the step check's near pairs: computed)
      const bool defer = defer_ && paused_ == 0;
      paused_ -= paused_ > 0;
      narrow_.near_into(data, influence_, found_, defer ? &deferral_ : nullptr);
    } else {
      found_ = narrow_.last();
    }
    deferred_ = deferral_.pairs.size();
    if (deferred_ > 0) J_ = data.J;
    bounds();
  }

  // After a solve: the step dq's joint motions (what the next pass expects of its step),
  // and the deferred pairs dq may close by more than their rows allow (to first order,
  // closes_within) computed, their rows (those within range) added. Whether the tick must
  // be solved again with them: when one does not hold at dq, or when daqp found dq
  // (guessed false). The active-set guess's step depends on its active set alone, which
  // rows that hold leave as it is: it is the very step a solve with them finds. daqp's
  // path, and so its step to round-off, depends on every row.
  bool resolve_closing(const Data &data, const double *dq, bool guessed) {
    if (!defer_) return false;
    narrow_.joint_motions(data.J, dq);
    if (deferral_.pairs.empty()) return false;
    bool added = false, again = false;
    auto &pairs = deferral_.pairs;
    const size_t nv = size_t(data.J.cols());
    for (size_t i = 0; i < pairs.size();) {
      if (narrow_.closes_within(pairs[i], deferral_.allowed(pairs[i].lower))) {
        ++i;
        continue;
      }
      if (narrow_.resolve(pairs[i], J_, influence_, found_)) {
        added = true;
        const Eigen::Map<const Eigen::VectorXd> row(&found_.rows[found_.rows.size() - nv],
                                                    Eigen::Index(nv)), step(dq, Eigen::Index(nv));
        again |= !guessed ||
                 !(row.dot(step) >= lower_bound(found_.d.back(), found_.pair.back()));
      }
      pairs.erase(pairs.begin() + Eigen::Index(i));
      ++resolved;
    }
    if (added) bounds();
    solved_again += again;
    if (again) paused_ = pause;
    return again;
  }

  // Every deferred pair computed, its row added: the rows as a pass without deferral finds
  // them (what found and lower give, and elastic mode takes).
  void complete() {
    if (deferral_.pairs.empty()) return;
    for (const auto &p : deferral_.pairs) narrow_.resolve(p, J_, influence_, found_);
    deferral_.pairs.clear();
    bounds();
  }

  // the fraction of the step dq from q that limit_step keeps, over this tick's pairs (every
  // other pair out of range; a deferred one at least its lower bound apart, computed when
  // the step check takes it: the very fraction of a pass without deferral)
  double limit(const double *q, const double *dq) {
    if (deferral_.pairs.empty()) return limit_found(q, dq);
    given_pairs_.assign(found_.pair.begin(), found_.pair.end());
    given_d_.assign(found_.d.begin(), found_.d.end());
    for (const auto &p : deferral_.pairs) {
      given_pairs_.push_back(Eigen::Index(p.pair));
      given_d_.push_back(p.lower);
    }
    const double fraction = narrow_.limit(q, dq, given_pairs_.data(), given_d_.data(),
                                          given_pairs_.size(), near_, floor_, influence_);
    if (!narrow_.checked_any(deferral_.pairs)) return fraction;
    ++rechecked;
    narrow_.put_back();
    complete();
    return limit_found(q, dq);
  }

  size_t size() const { return found_.size(); }
  // how many pairs the last write deferred
  size_t deferred() const { return deferred_; }
  // so far: deferred pairs computed after a solve (the step might close them more than
  // their rows allow), ticks solved again with rows so added, and step checks done again
  // (one took a deferred pair)
  size_t resolved = 0, solved_again = 0, rechecked = 0;
  const double *rows() const { return found_.rows.data(); }
  const double *lower() const { return lower_.data(); }
  const double *upper() const { return upper_.data(); }
  const int64_t *keys() const { return keys_.data(); }
  // the last tick's (pair, d, p_a, p_b, n, rows) and its lower bounds, as new arrays (every
  // pair in range: see complete)
  nb::tuple found() {
    complete();
    return found_.arrays();
  }
  nb::object lower_array() {
    complete();
    double *out;
    nb::object result = new_vector(lower_.size(), out);
    std::copy(lower_.begin(), lower_.end(), out);
    return result;
  }
  // whether the last limit checked a trial step (the placements are then left at it)
  bool checked() const { return narrow_.checked() > 0; }

 private:
  // the damper's bounds and keys of found_'s rows, in pair order
  void bounds() {
    found_.sort_by_pair();
    const size_t K = found_.size();
    lower_.resize(K);
    upper_.assign(K, NO_BOUND);  // (every row's: no upper bound)
    keys_.resize(K);
    for (size_t i = 0; i < K; ++i) {
      lower_[i] = lower_bound(found_.d[i], found_.pair[i]);
      keys_[i] = (slot_ << 32) + int64_t(found_.pair[i]);
    }
  }

  // the lower bound of the row of `pair` at distance d
  double lower_bound(double d, Eigen::Index pair) const {
    return damper_at(d, 0.0, dt_, gain_, aims_[size_t(pair)], influence_);
  }

  double limit_found(const double *q, const double *dq) {
    return narrow_.limit(q, dq, found_.pair.data(), found_.d.data(), found_.size(), near_,
                         floor_, influence_);
  }

  nb::object narrow_obj_;  // kept alive
  CollisionNarrow &narrow_;
  int64_t slot_;
  double gain_, aim_, influence_, near_, floor_;
  std::vector<double> aims_;  // per pair of the scene
  double dt_ = 0;
  CollisionNarrow::Found found_;
  std::vector<double> lower_, upper_;
  std::vector<int64_t> keys_;
  CollisionNarrow::Deferral deferral_;
  size_t deferred_ = 0;
  Data::Matrix6x J_;  // the joint Jacobians at the pass, for the deferred pairs' rows
  std::vector<Eigen::Index> given_pairs_;  // scratch: limit's pairs ...
  std::vector<double> given_d_;            // ... and their distances (or lower bounds)

 public:
  bool defer_ = true;  // whether a new pass defers rows (false: every row written)
  // After a tick solved again for a deferred row, this many passes defer none: ticks solved
  // again come in runs (a robot pressing on a contact), and there each costs a second solve
  // (TALOS's self-collision benchmark: 0.86-0.90 of the tick's time with 16, the same steps)
  size_t pause = 16, paused_ = 0;
};

// A collision tick in one call: the damper's rows written at conf (see CollisionDamper),
// the tick built and solved under them (solve_rows), the step shortened by limit_step's
// fraction (step_fraction), then taken by conf's integration: the new q. None when there is
// no step (last_flag_ <= 0: daqp's exitflag, or 0 for a step that is not finite; the caller
// finishes the tick, elastic mode included, from the damper's rows), or when q (+) dq is not
// finite (last_flag_ > 0, dq written, shortened).
nb::object StackKernel::step_collisions(nb::handle conf, double dt, Daqp &daqp, Buffer dq,
                                        CollisionDamper &rows, bool fresh,
                                        double rank_tolerance, Integrator &integrate) {
  if (dq.size() != size_t(nv_)) throw nb::value_error("StackKernel.step_collisions: dq of the wrong size");
  double clock = now();
  auto lap = [&](size_t phase) {
    const double t = now();
    seconds_[phase] += t - clock;
    clock = t;
  };
  const Data &data = use(conf);
  rows.write(data, dt, fresh);
  lap(0);
  build(conf, dt);
  lap(1);
  fraction_ = 1.0;
  if (rows.deferred() > 0) keep_guess();
  for (bool again = true; again;) {  // (again: rows a deferred pair needs after all)
    const size_t K = rows.size(), guessed = guessed_;
    last_flag_ = solve_built(daqp, rows.rows(), rows.lower(), rows.upper(), K, K,
                             rank_tolerance, dq.data(), rows.keys());
    again = last_flag_ > 0 && rows.resolve_closing(data, dq.data(), guessed_ > guessed);
    if (again) put_back_guess();  // (the next solve starts as this one did)
  }
  lap(2);
  if (last_flag_ <= 0) {
    rows.complete();  // (the caller's elastic mode takes every row)
    return nb::none();
  }
  Values q = values(get(conf, names::q), size_t(model_->nq), "q");
  fraction_ = rows.limit(q.data(), dq.data());
  if (fraction_ < 1.0)
    for (Eigen::Index i = 0; i < nv_; ++i) dq.data()[i] *= fraction_;
  lap(3);
  nb::object q_new = integrate.take(q, dq.data());
  lap(4);
  return q_new;
}

// out = x clipped into [lb, ub]; false (out untouched) when x holds NaN or infinity.
bool clip(Values x, Values lb, Values ub, Buffer out) {
  const size_t n = x.size();
  if (lb.size() != n || ub.size() != n || out.size() != n)
    throw nb::value_error("clip: arrays of inconsistent sizes");
  return clip_into(x.data(), lb.data(), ub.data(), out.data(), n);
}

}  // namespace

NB_MODULE(_kernel, m) {
  {
    nb::module_ numpy = nb::module_::import_("numpy");
    numpy_ndarray = reinterpret_cast<PyTypeObject *>(nb::object(numpy.attr("ndarray")).release().ptr());
    numpy_empty = nb::object(numpy.attr("empty")).release().ptr();
    numpy_float64 = numpy.attr("dtype")("float64").release().ptr();
    numpy_int64 = numpy.attr("dtype")("int64").release().ptr();
  }
  m.doc() = "wbik's compiled kernel: a Stack's compiled task rows and its QP, one call per build";
  m.attr("PIN_VERSION") = WBIK_PIN_VERSION;
  names::q = PyUnicode_InternFromString("q");
  names::model = PyUnicode_InternFromString("model");
  names::data = PyUnicode_InternFromString("data");
  names::target = PyUnicode_InternFromString("target");
  names::feedforward = PyUnicode_InternFromString("feedforward");
  names::com_ready = PyUnicode_InternFromString("_com_ready");
  m.def("contact_residual", &contact_residual, nb::arg("conf"), nb::arg("frame"),
        nb::arg("pose").none(), nb::arg("surface"), nb::arg("jlog_identity"), nb::arg("J"));
  m.def("contact_rows", &contact_rows, nb::arg("conf"), nb::arg("frame"), nb::arg("pose"),
        nb::arg("surface"), nb::arg("jlog_identity"), nb::arg("predicted"),
        nb::arg("has_predicted"), nb::arg("drift_cap"), nb::arg("E"), nb::arg("f"));
  m.def("polygon_rows", &polygon_rows, nb::arg("data"), nb::arg("normals"), nb::arg("bound"),
        nb::arg("scale"), nb::arg("rows"), nb::arg("upper"));
  m.def("step_end_error", &step_end_error, nb::arg("model"), nb::arg("data"), nb::arg("q"),
        nb::arg("dq"), nb::arg("frames"), nb::arg("poses"), nb::arg("surface"));
  m.def("frame_errors", &frame_errors, nb::arg("data"), nb::arg("frame"), nb::arg("target"));
  m.def("moved_pose", &moved_pose, nb::arg("pose").none(), nb::arg("position"),
        nb::arg("largest"));
  m.def("checked_pose", &checked_pose, nb::arg("pose").none(), nb::arg("tolerance"),
        nb::arg("largest"));
  m.def("clip", &clip, nb::arg("x"), nb::arg("lb"), nb::arg("ub"), nb::arg("out"));
  m.def("damper_lower", &damper_lower, nb::arg("d"), nb::arg("approach"), nb::arg("dt"),
        nb::arg("gain"), nb::arg("aim"), nb::arg("influence"));
  nb::class_<CollisionNarrow>(m, "CollisionNarrow")
      .def(nb::init<nb::object, nb::object, nb::object, std::vector<Eigen::Index>,
                    std::vector<Eigen::Index>, nb::object, std::vector<Eigen::Index>, bool,
                    bool, size_t>(),
           nb::arg("model"), nb::arg("geometry"), nb::arg("geometry_data"), nb::arg("joint_a"),
           nb::arg("joint_b"), nb::arg("broad") = nb::none(),
           nb::arg("unbounded") = std::vector<Eigen::Index>(), nb::arg("coherent") = true,
           nb::arg("every_pair") = false, nb::arg("threads") = 1)
      .def("__call__", &CollisionNarrow::operator(), nb::arg("data"), nb::arg("candidates"),
           nb::arg("below"))
      .def("near", &CollisionNarrow::near, nb::arg("data"), nb::arg("below"))
      .def("pair_distances", &CollisionNarrow::pair_distances, nb::arg("data"),
           nb::arg("pairs"))
      .def("limit_step", &CollisionNarrow::limit_step, nb::arg("q"), nb::arg("dq"),
           nb::arg("pairs"), nb::arg("d"), nb::arg("near"), nb::arg("floor"),
           nb::arg("beyond"))
      .def("last", [](const CollisionNarrow &n) { return n.last().arrays(); })
      .def_prop_ro("skipped", &CollisionNarrow::skipped)
      .def_prop_ro("tested", &CollisionNarrow::tested)
      .def_prop_ro("reused", &CollisionNarrow::reused)
      .def_prop_ro("seconds", [](const CollisionNarrow &n) {
        const auto &t = n.seconds();
        return nb::make_tuple(t[0], t[1], t[2]);
      })
      .def_prop_ro("candidates", &CollisionNarrow::candidates)
      .def_prop_ro("checked", &CollisionNarrow::checked)
      .def_prop_ro("at_risk", &CollisionNarrow::at_risk)
      .def_prop_ro("threads", &CollisionNarrow::threads)
      .def_prop_ro("worker_queries", &CollisionNarrow::worker_queries);
  nb::class_<CollisionDamper>(m, "CollisionDamper")
      .def(nb::init<nb::object, int64_t, double, double, std::vector<double>, double, double,
                    double>(),
           nb::arg("narrow"), nb::arg("slot"), nb::arg("gain"), nb::arg("aim"), nb::arg("aims"),
           nb::arg("influence"), nb::arg("near"), nb::arg("floor"))
      .def("found", &CollisionDamper::found)
      .def("lower", &CollisionDamper::lower_array)
      .def_prop_ro("checked", &CollisionDamper::checked)
      .def_prop_ro("deferred", &CollisionDamper::deferred)
      .def_rw("defer", &CollisionDamper::defer_)
      .def_rw("pause", &CollisionDamper::pause)
      .def_ro("resolved", &CollisionDamper::resolved)
      .def_ro("solved_again", &CollisionDamper::solved_again)
      .def_ro("rechecked", &CollisionDamper::rechecked);
  nb::class_<IKStep>(m, "IKStep")
      .def(nb::init<Values, std::vector<Eigen::Index>, Values, Values, double, double>(),
           nb::arg("sqrt_w"), nb::arg("q_of_v"), nb::arg("lower"), nb::arg("upper"),
           nb::arg("primal_tol"), nb::arg("eps_prox"))
      .def("__call__", &IKStep::operator(), nb::arg("J"), nb::arg("b"), nb::arg("mu"),
           nb::arg("q"));
  nb::class_<IKFinish>(m, "IKFinish")
      .def(nb::init<std::vector<Eigen::Index>, Values, Values, std::vector<Eigen::Index>, Values,
                    Values>(),
           nb::arg("wrap"), nb::arg("wrap_lower"), nb::arg("wrap_upper"), nb::arg("box"),
           nb::arg("box_lower"), nb::arg("box_upper"))
      .def("__call__", &IKFinish::operator(), nb::arg("q"), nb::arg("ref"));
  nb::class_<AnalyticBranches>(m, "AnalyticBranches")
      .def(nb::init<std::vector<Eigen::Index>, std::vector<int>, Values, Values>(),
           nb::arg("q_index"), nb::arg("continuous"), nb::arg("lo"), nb::arg("hi"))
      .def("__call__", &AnalyticBranches::operator(), nb::arg("Q"), nb::arg("ref"));
  m.attr("DAQP_VERSION") = DAQP_ABI_VERSION;
  m.def("bind_daqp", &bind_daqp, nb::arg("path"));
  nb::class_<Daqp>(m, "Daqp")
      .def(nb::init<double, double>(), nb::arg("primal_tol"), nb::arg("eps_prox"))
      .def("__call__", &Daqp::operator(), nb::arg("H"), nb::arg("g"), nb::arg("A"),
           nb::arg("upper"), nb::arg("lower"), nb::arg("sense"))
      .def("reduced", &Daqp::reduced, nb::arg("H"), nb::arg("g"), nb::arg("lb"), nb::arg("ub"),
           nb::arg("C"), nb::arg("l"), nb::arg("u"), nb::arg("E"), nb::arg("f"),
           nb::arg("rank_tolerance"))
      .def_prop_ro("iterations", &Daqp::iterations);
  nb::class_<Hierarchy>(m, "Hierarchy")
      .def(nb::init<std::vector<nb::object>, std::vector<Values>, Buffer, Buffer, Buffer, double,
                    nb::object>(),
           nb::arg("levels"), nb::arg("diagonal_rows"), nb::arg("lb"), nb::arg("ub"),
           nb::arg("steps"), nb::arg("conditioning"), nb::arg("box").none())
      .def("solve", &Hierarchy::solve, nb::arg("conf"), nb::arg("dt"), nb::arg("daqp"),
           nb::arg("rows").none(), nb::arg("lower").none(), nb::arg("upper").none(),
           nb::arg("mi"), nb::arg("rank_tolerance"), nb::arg("keys") = nb::none())
      .def("step", &hierarchy_step, nb::arg("conf"), nb::arg("dt"), nb::arg("daqp"),
           nb::arg("rank_tolerance"), nb::arg("dq"), nb::arg("integrate"))
      .def_ro("last_flag", &Hierarchy::last_flag_);
  nb::class_<Integrator>(m, "Integrator")
      .def(nb::init<nb::object, nb::object, std::vector<Eigen::Index>, Values, Values,
                    std::vector<Eigen::Index>>(),
           nb::arg("model"), nb::arg("data"), nb::arg("limited"), nb::arg("lower"),
           nb::arg("upper"), nb::arg("frames"))
      .def("__call__", &Integrator::operator(), nb::arg("q"), nb::arg("v"));
  nb::class_<TaskRows>(m, "TaskRows")
      .def(nb::init<nb::object, Buffer, Buffer, std::vector<Eigen::Index>>(), nb::arg("model"),
           nb::arg("A"), nb::arg("b"), nb::arg("frames"))
      .def("add_task", &TaskRows::add_task, nb::arg("task"), nb::arg("row"),
           nb::arg("ff_scale"), nb::arg("kind"), nb::arg("frame"), nb::arg("offset"),
           nb::arg("axes"))
      .def("evaluate", &TaskRows::evaluate, nb::arg("conf"));
  nb::class_<StackKernel, TaskRows>(m, "StackKernel")
      .def(nb::init<nb::object, Buffer, Buffer, Buffer, Buffer, Values, Values, Values, Buffer,
                    Buffer, Values, Values>(),
           nb::arg("model"), nb::arg("A"), nb::arg("b"), nb::arg("H"), nb::arg("g"),
           nb::arg("scale_rows"), nb::arg("scale_b"), nb::arg("h_diagonal"), nb::arg("lb"),
           nb::arg("ub"), nb::arg("rate_lb"), nb::arg("rate_ub"))
      .def("add_diagonal", &StackKernel::add_diagonal, nb::arg("posture"), nb::arg("task"),
           nb::arg("e"), nb::arg("selection"), nb::arg("scale"), nb::arg("ff_scale"))
      .def("add_position_limit", &StackKernel::add_position_limit, nb::arg("v"), nb::arg("q"),
           nb::arg("lower"), nb::arg("upper"))
      .def("build", &StackKernel::build, nb::arg("conf"), nb::arg("dt"))
      .def("solve", &StackKernel::solve, nb::arg("conf"), nb::arg("dt"), nb::arg("daqp"),
           nb::arg("dq"))
      .def("step", &stack_step, nb::arg("conf"), nb::arg("dt"), nb::arg("daqp"), nb::arg("dq"),
           nb::arg("integrate"))
      .def_ro("last_flag", &StackKernel::last_flag_)
      .def_rw("guess_active_bounds", &StackKernel::guess_)
      .def_ro("guessed", &StackKernel::guessed_)
      .def_prop_ro("guess_attempts", [](const StackKernel &k) { return k.set_guess().attempts; })
      .def_prop_ro("guess_gave_up", [](const StackKernel &k) { return k.set_guess().gave_up; })
      .def("solve_rows", &StackKernel::solve_rows, nb::arg("conf"), nb::arg("dt"),
           nb::arg("daqp"), nb::arg("dq"), nb::arg("rows"), nb::arg("lower"), nb::arg("upper"),
           nb::arg("mi"), nb::arg("rank_tolerance"), nb::arg("keys") = nb::none())
      .def("bind_rows", &StackKernel::bind_rows, nb::arg("rows"), nb::arg("lower"),
           nb::arg("upper"), nb::arg("mi"), nb::arg("contacts"), nb::arg("contact_rows"),
           nb::arg("polygons"), nb::arg("polygon_rows"), nb::arg("jlog_identity"),
           nb::arg("drift_cap"), nb::arg("step_data").none())
      .def("solve_bound_rows", &StackKernel::solve_bound_rows, nb::arg("conf"), nb::arg("dt"),
           nb::arg("daqp"), nb::arg("dq"), nb::arg("rank_tolerance"))
      .def("step_bound_rows", &stack_step_bound_rows, nb::arg("conf"), nb::arg("dt"),
           nb::arg("daqp"), nb::arg("dq"), nb::arg("rank_tolerance"), nb::arg("tolerance"),
           nb::arg("integrate"))
      .def("step_collisions", &StackKernel::step_collisions, nb::arg("conf"), nb::arg("dt"),
           nb::arg("daqp"), nb::arg("dq"), nb::arg("rows"), nb::arg("fresh"),
           nb::arg("rank_tolerance"), nb::arg("integrate"))
      .def_prop_ro("step_fraction", &StackKernel::step_fraction)
      .def_prop_ro("seconds", [](const StackKernel &k) {
        const auto &t = k.seconds();
        return nb::make_tuple(t[0], t[1], t[2], t[3], t[4]);
      })
      .def_prop_ro("step_end", &StackKernel::step_end)
      .def_prop_ro("writes_bounds", &StackKernel::writes_bounds);
}
