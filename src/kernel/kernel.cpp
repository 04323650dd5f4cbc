// wbik._kernel: one call per build writes the rows of the compiled tasks and forms the
// least-squares QP of a Stack (see wbik/stack.py for the formulas, which this mirrors).
//
// The kernel works on the very pinocchio::Model and Data that wbik's Python side holds (taken
// from Pinocchio's boost.python objects, never copied): the kinematics pass stays the
// Configuration's, and the kernel only reads it.

#include <boost/python.hpp>

#include <pinocchio/algorithm/center-of-mass.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>
#include <pinocchio/spatial/explog.hpp>
#include <pinocchio/spatial/skew.hpp>

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include <string>
#include <vector>

namespace nb = nanobind;
namespace bp = boost::python;

using Model = pinocchio::Model;
using Data = pinocchio::Data;
using RowMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using RowMap = Eigen::Map<RowMatrix>;
using VectorMap = Eigen::Map<Eigen::VectorXd>;
using Rotation = Eigen::Matrix<double, 3, 3, Eigen::RowMajor>;
// numpy arrays the Stack owns (C order), written in place
using Buffer = nb::ndarray<double, nb::c_contig, nb::device::cpu>;
using Values = nb::ndarray<const double, nb::c_contig, nb::device::cpu>;

namespace {

// A Pinocchio object (pin.Model, pin.Data, pin.SE3) as the C++ object it wraps.
template <class T>
T &wrapped(nb::handle obj, const char *what) {
  bp::extract<T &> get(obj.ptr());
  if (!get.check()) throw nb::type_error((std::string("expected ") + what).c_str());
  return get();
}

// A float64 numpy array of `size` values (a task's target), read without a copy when it is one.
Values values(nb::handle obj, size_t size, const char *what) {
  Values v = nb::cast<Values>(obj);
  if (v.size() != size) throw nb::value_error((std::string(what) + " has the wrong size").c_str());
  return v;
}

enum class Kind { Pose, Position, Orientation, Com };

struct Compiled {  // a task whose rows the kernel writes
  Kind kind;
  nb::object task;  // read each build: its target
  Eigen::Index frame, row;
  Eigen::Vector3d offset;   // Position: the point in the frame's axes
  std::vector<int> axes;    // Com: the world axes kept
};

struct Feedforward {  // every dense task: its target's velocity, when a motion sets one
  nb::object task;
  Eigen::Index row;
  Eigen::VectorXd scale;  // sqrt(weight) (1 - gain)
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

class StackKernel {
 public:
  StackKernel(nb::object model, Buffer A, Buffer b, Buffer H, Buffer g, Values scale_rows,
              Values scale_b, Values h_diagonal, Buffer lb, Buffer ub, Values rate_lb,
              Values rate_ub)
      : model_obj_(model), model_(&wrapped<Model>(model, "a pin.Model")), A_buf_(A), b_buf_(b),
        H_buf_(H), g_buf_(g), lb_buf_(lb), ub_buf_(ub), rate_lb_(rate_lb), rate_ub_(rate_ub),
        m_(A.ndim() == 2 ? A.shape(0) : 0), nv_(model_->nv), J6_(6, model_->nv),
        Jlog6_(6, 6), difference_(model_->nv) {
    if (A.ndim() != 2 || A.shape(1) != size_t(nv_) || b.size() != size_t(m_) ||
        H.size() != size_t(nv_ * nv_) || g.size() != size_t(nv_) || lb.size() != size_t(nv_) ||
        ub.size() != size_t(nv_) || rate_lb.size() != size_t(nv_) ||
        rate_ub.size() != size_t(nv_) ||
        scale_rows.size() != size_t(m_) || scale_b.size() != size_t(m_) ||
        h_diagonal.size() != size_t(nv_))
      throw nb::value_error("StackKernel: buffers of inconsistent shapes");
    scale_rows_ = Eigen::Map<const Eigen::VectorXd>(scale_rows.data(), m_);
    scale_b_ = Eigen::Map<const Eigen::VectorXd>(scale_b.data(), m_);
    h_diagonal_ = Eigen::Map<const Eigen::VectorXd>(h_diagonal.data(), nv_);
  }

  void add(const std::string &kind, nb::object task, Eigen::Index frame, Eigen::Index row,
           Values offset, std::vector<int> axes) {
    Compiled c{Kind::Pose, task, frame, row, Eigen::Vector3d::Zero(), axes};
    Eigen::Index dim = 0;
    if (kind == "pose") c.kind = Kind::Pose, dim = 6;
    else if (kind == "position") c.kind = Kind::Position, dim = 3;
    else if (kind == "orientation") c.kind = Kind::Orientation, dim = 3;
    else if (kind == "com") c.kind = Kind::Com, dim = Eigen::Index(axes.size());
    else throw nb::value_error(("unknown compiled task kind " + kind).c_str());
    if (c.kind != Kind::Com && (frame < 0 || frame >= Eigen::Index(model_->nframes)))
      throw nb::value_error("frame index out of range");
    for (int a : axes)
      if (a < 0 || a > 2) throw nb::value_error("CoM axes are 0, 1, 2");
    if (row < 0 || row + dim > m_) throw nb::value_error("task rows out of range");
    if (offset.size() == 3) c.offset = Eigen::Map<const Eigen::Vector3d>(offset.data());
    compiled_.push_back(std::move(c));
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

  void add_feedforward(nb::object task, Eigen::Index row, Values scale) {
    if (row < 0 || row + Eigen::Index(scale.size()) > m_)
      throw nb::value_error("task rows out of range");
    feedforward_.push_back(
        {task, row, Eigen::Map<const Eigen::VectorXd>(scale.data(), scale.size())});
  }

  // Rows of the compiled tasks at conf's kinematics (raw: e and J), then for all rows:
  // A <- sqrt(W) A, b <- sqrt(W) gain e - dt sqrt(W) (1 - gain) v*, H = A^T A + diag, g = A^T b;
  // then the compiled diagonal tasks' share of g, and the box when its limits were added.
  void build(nb::handle conf, double dt) {
    // conf's own model and data (the tasks' robot may be another one loaded alike)
    nb::object model = conf.attr("model");
    if (!model.is(model_obj_)) {
      const Model &other = wrapped<Model>(model, "a pin.Model");
      if (other.nv != model_->nv || other.nq != model_->nq || other.nframes != model_->nframes)
        throw nb::value_error("StackKernel: the configuration's model differs from the stack's");
      model_obj_ = model;
      model_ = &other;
    }
    Data &data = wrapped<Data>(conf.attr("data"), "a pin.Data");
    RowMap A(A_buf_.data(), m_, nv_);
    VectorMap b(b_buf_.data(), m_);
    for (const Compiled &c : compiled_) write_rows(c, conf, data, A, b);
    A.array().colwise() *= scale_rows_.array();
    b.array() *= scale_b_.array();
    for (const Feedforward &f : feedforward_) {
      nb::object v = f.task.attr("feedforward");
      if (v.is_none()) continue;
      Values ff = values(v, size_t(f.scale.size()), "a task's feedforward");
      b.segment(f.row, f.scale.size()).array() -=
          (dt * f.scale.array()) * Eigen::Map<const Eigen::ArrayXd>(ff.data(), ff.size());
    }
    RowMap H(H_buf_.data(), nv_, nv_);
    H.noalias() = A.transpose() * A;
    H.diagonal() += h_diagonal_;
    VectorMap g(g_buf_.data(), nv_);
    g.noalias() = A.transpose() * b;
    if (diagonal_.empty() && !bounds_) return;
    Values q = values(conf.attr("q"), size_t(model_->nq), "q");
    const Eigen::Map<const Eigen::VectorXd> qv(q.data(), model_->nq);
    for (Diagonal &d : diagonal_) add_diagonal_rows(d, qv, g, dt);
    if (bounds_) write_bounds(qv);
  }

 private:
  void write_rows(const Compiled &c, nb::handle conf, Data &data, RowMap &A, VectorMap &b) {
    switch (c.kind) {
      case Kind::Pose: {  // e = log6(T*^-1 T_F), J = Jlog6 J_F^local
        const auto &target = wrapped<pinocchio::SE3>(c.task.attr("target"), "an SE3 target");
        const pinocchio::SE3 error = target.actInv(data.oMf[c.frame]);
        b.segment<6>(c.row) = pinocchio::log6(error).toVector();
        pinocchio::Jlog6(error, Jlog6_);
        frame_jacobian(c.frame, data, pinocchio::LOCAL);
        A.middleRows(c.row, 6).noalias() = Jlog6_ * J6_;
        break;
      }
      case Kind::Orientation: {  // e = log3(R*^T R_F), J = Jlog3 J_F^local[3:]
        Values t = values(c.task.attr("target"), 9, "a rotation target");
        const Eigen::Matrix3d error =
            Eigen::Map<const Rotation>(t.data()).transpose() * data.oMf[c.frame].rotation();
        b.segment<3>(c.row) = pinocchio::log3(error);
        Eigen::Matrix3d Jlog3;
        pinocchio::Jlog3(error, Jlog3);
        frame_jacobian(c.frame, data, pinocchio::LOCAL);
        A.middleRows(c.row, 3).noalias() = Jlog3 * J6_.bottomRows<3>();
        break;
      }
      case Kind::Position: {  // e = p + R v - p*, J = J_lin - [R v]_x J_ang (world axes)
        Values t = values(c.task.attr("target"), 3, "a position target");
        const pinocchio::SE3 &pose = data.oMf[c.frame];
        const Eigen::Vector3d lever = pose.rotation() * c.offset;
        b.segment<3>(c.row) =
            pose.translation() + lever - Eigen::Map<const Eigen::Vector3d>(t.data());
        frame_jacobian(c.frame, data, pinocchio::LOCAL_WORLD_ALIGNED);
        A.middleRows(c.row, 3) = J6_.topRows<3>();
        A.middleRows(c.row, 3).noalias() -= pinocchio::skew(lever) * J6_.bottomRows<3>();
        break;
      }
      case Kind::Com: {  // e = (c - c*)[axes], J = J_com[axes] (world axes)
        if (!nb::cast<bool>(conf.attr("_com_ready"))) {
          pinocchio::jacobianCenterOfMass(*model_, data, false);
          conf.attr("_com_ready") = true;
        }
        Values t = values(c.task.attr("target"), 3, "a CoM target");
        for (size_t i = 0; i < c.axes.size(); ++i) {
          const int a = c.axes[i];
          b[c.row + i] = data.com[0][a] - t.data()[a];
          A.row(c.row + i) = data.Jcom.row(a);
        }
        break;
      }
    }
  }

  // e = (q (-) q*)[selection] (posture) or 0; g[selection] += weight gain e
  // - weight (1 - gain) dt v* (its feedforward, when a motion sets one).
  void add_diagonal_rows(Diagonal &d, const Eigen::Map<const Eigen::VectorXd> &q, VectorMap &g,
                         double dt) {
    double *e = d.e.data();
    const size_t dim = d.selection.size();
    if (d.posture) {
      Values target = values(d.task.attr("target"), size_t(model_->nq), "a posture target");
      pinocchio::difference(*model_, Eigen::Map<const Eigen::VectorXd>(target.data(), model_->nq),
                            q, difference_);
      for (size_t i = 0; i < dim; ++i) e[i] = difference_[d.selection[i]];
    } else {
      std::fill(e, e + dim, 0.0);
    }
    nb::object v = d.task.attr("feedforward");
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

  static void check_indices(const std::vector<Eigen::Index> &index, Eigen::Index n,
                            const char *what) {
    for (Eigen::Index i : index)
      if (i < 0 || i >= n) throw nb::value_error((std::string(what) + " index out of range").c_str());
  }

  void frame_jacobian(Eigen::Index frame, Data &data, pinocchio::ReferenceFrame reference) {
    J6_.setZero();
    pinocchio::getFrameJacobian(*model_, data, pinocchio::FrameIndex(frame), reference, J6_);
  }

  nb::object model_obj_;  // the model of the last build (kept alive)
  const Model *model_;
  Buffer A_buf_, b_buf_, H_buf_, g_buf_, lb_buf_, ub_buf_;
  Values rate_lb_, rate_ub_;  // the Stack's rate box, refreshed by it when dt changes
  Eigen::Index m_, nv_;
  Eigen::VectorXd scale_rows_, scale_b_, h_diagonal_;
  std::vector<Compiled> compiled_;
  std::vector<Feedforward> feedforward_;
  std::vector<Diagonal> diagonal_;
  std::vector<PositionLimit> limits_;
  bool bounds_ = false;
  Data::Matrix6x J6_;
  Eigen::Matrix<double, 6, 6> Jlog6_;
  Eigen::VectorXd difference_;
};

}  // namespace

NB_MODULE(_kernel, m) {
  m.doc() = "wbik's compiled kernel: a Stack's compiled task rows and its QP, one call per build";
  m.attr("PIN_VERSION") = WBIK_PIN_VERSION;
  nb::class_<StackKernel>(m, "StackKernel")
      .def(nb::init<nb::object, Buffer, Buffer, Buffer, Buffer, Values, Values, Values, Buffer,
                    Buffer, Values, Values>(),
           nb::arg("model"), nb::arg("A"), nb::arg("b"), nb::arg("H"), nb::arg("g"),
           nb::arg("scale_rows"), nb::arg("scale_b"), nb::arg("h_diagonal"), nb::arg("lb"),
           nb::arg("ub"), nb::arg("rate_lb"), nb::arg("rate_ub"))
      .def("add_diagonal", &StackKernel::add_diagonal, nb::arg("posture"), nb::arg("task"),
           nb::arg("e"), nb::arg("selection"), nb::arg("scale"), nb::arg("ff_scale"))
      .def("add_position_limit", &StackKernel::add_position_limit, nb::arg("v"), nb::arg("q"),
           nb::arg("lower"), nb::arg("upper"))
      .def("add", &StackKernel::add, nb::arg("kind"), nb::arg("task"), nb::arg("frame"),
           nb::arg("row"), nb::arg("offset"), nb::arg("axes"))
      .def("add_feedforward", &StackKernel::add_feedforward, nb::arg("task"), nb::arg("row"),
           nb::arg("scale"))
      .def("build", &StackKernel::build, nb::arg("conf"), nb::arg("dt"))
      .def_prop_ro("writes_bounds", &StackKernel::writes_bounds);
}
