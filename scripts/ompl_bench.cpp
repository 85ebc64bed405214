// Peer harness for scripts/bench-planning.sh and scripts/bench-planning-car.sh: OMPL 1.5
// (Debian libompl-dev) RRT* / Informed RRT* over SE(2), or RRT* in OMPL's Reeds–Shepp state
// space (`rrtstar-rs`), with FCL 0.7.0 box-vs-OcTree state validity, on the same maps and pairs
// as `lidarnav plan --pairs`.
//
//   ompl_bench MAP(.bt|voxels.txt) PAIRS rrtstar|informed|rrtstar-rs TIME XMIN XMAX YMIN YMAX
//              [L W H Z [TURN_RADIUS]]
//
// `rrtstar-rs`: ReedsSheppStateSpace at TURN_RADIUS (default 0.32 / tan 30° m); the length
// printed is the solution's length in that space (the distance driven, reverse included),
// not the chords between its states.
// PAIRS: lines `sx sy syaw gx gy [reference]`. Goal: the disk of 0.25 m around (gx, gy), any
// yaw (sampled goal yaw = start→goal heading). Motions: OMPL's DiscreteMotionValidator at its
// default resolution. Prints one JSON line per pair (same fields as lidarnav).
#include <fcl/fcl.h>
#include <octomap/octomap.h>
#include <ompl/base/goals/GoalSampleableRegion.h>
#include <ompl/base/objectives/PathLengthOptimizationObjective.h>
#include <ompl/base/spaces/ReedsSheppStateSpace.h>
#include <ompl/base/spaces/SE2StateSpace.h>
#include <ompl/geometric/PathGeometric.h>
#include <ompl/geometric/planners/rrt/InformedRRTstar.h>
#include <ompl/geometric/planners/rrt/RRTstar.h>
#include <ompl/util/Console.h>
#include <ompl/util/RandomNumbers.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

namespace ob = ompl::base;
namespace og = ompl::geometric;

static std::shared_ptr<octomap::OcTree> load_map(const std::string& path) {
  if (path.size() > 3 && path.substr(path.size() - 3) == ".bt") {
    auto t = std::make_shared<octomap::OcTree>(0.1);
    if (!t->readBinary(path)) std::exit(2);
    return t;
  }
  double res = 0.2;
  std::ifstream in(path);
  std::string line;
  auto t = std::make_shared<octomap::OcTree>(res);
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream ss(line);
    int i, j, k;
    if (ss >> i >> j >> k) t->updateNode(octomap::point3d((i + 0.5) * res, (j + 0.5) * res, (k + 0.5) * res), true);
  }
  t->updateInnerOccupancy();
  return t;
}

class DiskGoal : public ob::GoalSampleableRegion {
 public:
  DiskGoal(const ob::SpaceInformationPtr& si, double gx, double gy, double r, double yaw)
      : ob::GoalSampleableRegion(si), gx_(gx), gy_(gy), r_(r), yaw_(yaw) {
    setThreshold(1e-9);
  }
  double distanceGoal(const ob::State* s) const override {
    auto* st = s->as<ob::SE2StateSpace::StateType>();
    return std::max(0.0, std::hypot(st->getX() - gx_, st->getY() - gy_) - r_);
  }
  void sampleGoal(ob::State* s) const override {
    auto* st = s->as<ob::SE2StateSpace::StateType>();
    for (int k = 0; k < 100; ++k) {
      double rr = r_ * std::sqrt(rng_.uniform01()), a = rng_.uniformReal(-M_PI, M_PI);
      st->setXY(gx_ + rr * std::cos(a), gy_ + rr * std::sin(a));
      st->setYaw(yaw_);
      if (si_->isValid(s)) return;
    }
  }
  unsigned int maxSampleCount() const override { return 1000000; }

 private:
  double gx_, gy_, r_, yaw_;
  mutable ompl::RNG rng_;
};

int main(int argc, char** argv) {
  if (argc < 9) {
    std::cerr << "usage: ompl_bench MAP PAIRS rrtstar|informed TIME XMIN XMAX YMIN YMAX [L W H Z]\n";
    return 2;
  }
  ompl::msg::setLogLevel(ompl::msg::LOG_NONE);
  std::string map = argv[1], pairs = argv[2], planner = argv[3];
  double limit = std::atof(argv[4]);
  double b[4] = {std::atof(argv[5]), std::atof(argv[6]), std::atof(argv[7]), std::atof(argv[8])};
  double L = 0.4, W = 0.3, H = 0.6, Z = 0.3;
  double turn_radius = 0.32 / std::tan(30.0 * M_PI / 180.0);
  if (argc > 13) turn_radius = std::atof(argv[13]);
  bool rs = planner == "rrtstar-rs";
  if (argc > 12) {
    L = std::atof(argv[9]);
    W = std::atof(argv[10]);
    H = std::atof(argv[11]);
    Z = std::atof(argv[12]);
  }
  auto tree = load_map(map);
  auto geom = std::make_shared<fcl::OcTreed>(tree);
  auto box = std::make_shared<fcl::Boxd>(L, W, H);
  auto tree_obj = std::make_shared<fcl::CollisionObjectd>(geom, fcl::Transform3d::Identity());

  std::ifstream in(pairs);
  std::string line;
  int id = 0;
  while (std::getline(in, line)) {
    auto h = line.find('#');
    std::string body = h == std::string::npos ? line : line.substr(0, h);
    std::istringstream ss(body);
    std::vector<double> v;
    double x;
    while (ss >> x) v.push_back(x);
    if (v.size() < 5) continue;
    double ref = v.size() > 5 ? v[5] : NAN;
    ompl::RNG::setSeed(1000 + id);

    std::shared_ptr<ob::SE2StateSpace> space =
        rs ? std::make_shared<ob::ReedsSheppStateSpace>(turn_radius) : std::make_shared<ob::SE2StateSpace>();
    ob::RealVectorBounds bounds(2);
    bounds.setLow(0, b[0]);
    bounds.setHigh(0, b[1]);
    bounds.setLow(1, b[2]);
    bounds.setHigh(1, b[3]);
    space->setBounds(bounds);
    auto si = std::make_shared<ob::SpaceInformation>(space);
    auto checks = std::make_shared<std::atomic<long>>(0);
    auto box_obj = std::make_shared<fcl::CollisionObjectd>(box, fcl::Transform3d::Identity());
    si->setStateValidityChecker([=](const ob::State* s) {
      auto* st = s->as<ob::SE2StateSpace::StateType>();
      if (!si->satisfiesBounds(s)) return false;
      ++*checks;
      fcl::Transform3d tf = fcl::Transform3d::Identity();
      tf.linear() = Eigen::AngleAxisd(st->getYaw(), Eigen::Vector3d::UnitZ()).toRotationMatrix();
      tf.translation() = Eigen::Vector3d(st->getX(), st->getY(), Z);
      box_obj->setTransform(tf);
      box_obj->computeAABB();
      fcl::CollisionRequestd req;
      fcl::CollisionResultd res;
      fcl::collide(box_obj.get(), tree_obj.get(), req, res);
      return !res.isCollision();
    });
    si->setup();
    ob::ScopedState<ob::SE2StateSpace> start(space);
    start->setXY(v[0], v[1]);
    start->setYaw(v[2]);
    auto pdef = std::make_shared<ob::ProblemDefinition>(si);
    pdef->addStartState(start);
    double heading = std::atan2(v[4] - v[1], v[3] - v[0]);
    pdef->setGoal(std::make_shared<DiskGoal>(si, v[3], v[4], 0.25, heading));
    pdef->setOptimizationObjective(std::make_shared<ob::PathLengthOptimizationObjective>(si));
    std::shared_ptr<og::RRTstar> p;
    if (planner == "informed")
      p = std::make_shared<og::InformedRRTstar>(si);
    else
      p = std::make_shared<og::RRTstar>(si);
    p->setProblemDefinition(pdef);
    p->setup();
    auto t0 = std::chrono::steady_clock::now();
    double t_first = -1;
    pdef->setIntermediateSolutionCallback(
        [&](const ob::Planner*, const std::vector<const ob::State*>&, const ob::Cost) {
          if (t_first < 0) t_first = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        });
    ob::PlannerStatus st = p->ob::Planner::solve(limit);
    double total = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    bool exact = st == ob::PlannerStatus::EXACT_SOLUTION;
    double len = NAN;
    size_t wps = 0;
    if (exact) {
      auto path = pdef->getSolutionPath()->as<og::PathGeometric>();
      len = 0;
      wps = path->getStateCount();
      if (rs) len = path->length();
      for (size_t k = 1; k < wps && !rs; ++k) {
        auto* a = path->getState(k - 1)->as<ob::SE2StateSpace::StateType>();
        auto* c = path->getState(k)->as<ob::SE2StateSpace::StateType>();
        len += std::hypot(c->getX() - a->getX(), c->getY() - a->getY());
      }
    }
    std::printf("{\"id\":%d,\"peer\":\"ompl-1.5-%s\",\"success\":%s,\"length_xy\":", id, planner.c_str(),
                exact ? "true" : "false");
    if (exact) std::printf("%.6f", len); else std::printf("null");
    std::printf(",\"reference\":");
    if (std::isnan(ref)) std::printf("null"); else std::printf("%.6f", ref);
    std::printf(",\"ratio\":");
    if (exact && !std::isnan(ref)) std::printf("%.6f", len / ref); else std::printf("null");
    std::printf(",\"time_first_solution\":");
    if (t_first >= 0) std::printf("%.6f", t_first); else std::printf("null");
    std::printf(",\"time_total\":%.6f,\"iterations\":%u,\"state_checks\":%ld,\"waypoints\":%zu}\n", total,
                p->numIterations(), checks->load(), wps);
    std::fflush(stdout);
    ++id;
  }
  return 0;
}
