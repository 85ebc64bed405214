// Peer harness for scripts/bench-collision.sh and scripts/check-collision.sh: FCL 0.7.0
// (Debian libfcl-dev) box-vs-OcTree checks on the same queries lidarnav answers.
//
//   fcl_bench MAP(.bt|voxels.txt) QUERIES OUT discrete|continuous L W H [samples|step:METRES]
//
// QUERIES: `x y z yaw` (discrete) or `x0 y0 yaw0 x1 y1 yaw1 z` (continuous), `#` comments.
// OUT: each query followed by FCL's 0/1 verdict. Prints one JSON line with the timing.
// Continuous: fcl::continuousCollide with InterpMotion and CCDC_NAIVE (discrete checks at n
// evenly spaced times); `samples` fixes n (FCL's default 10), `step:0.005` picks n per motion so
// that no point of the box moves more than the step between samples.
#include <fcl/fcl.h>
#include <octomap/octomap.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <iostream>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

static std::shared_ptr<octomap::OcTree> load_map(const std::string& path) {
  if (path.size() > 3 && path.substr(path.size() - 3) == ".bt") {
    auto t = std::make_shared<octomap::OcTree>(0.1);
    if (!t->readBinary(path)) {
      std::cerr << "cannot read " << path << "\n";
      std::exit(2);
    }
    return t;
  }
  // voxel list: i j k per line, res 0.2 unless a "# res R" comment says otherwise
  double res = 0.2;
  std::ifstream in(path);
  if (!in) {
    std::cerr << "cannot open " << path << "\n";
    std::exit(2);
  }
  std::vector<std::array<int, 3>> vox;
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty()) continue;
    if (line[0] == '#') {
      auto p = line.find("res ");
      if (p != std::string::npos) res = std::atof(line.c_str() + p + 4);
      continue;
    }
    std::istringstream ss(line);
    int i, j, k;
    if (ss >> i >> j >> k) vox.push_back({i, j, k});
  }
  auto t = std::make_shared<octomap::OcTree>(res);
  for (auto& v : vox) {
    octomap::point3d c((v[0] + 0.5) * res, (v[1] + 0.5) * res, (v[2] + 0.5) * res);
    t->updateNode(c, true);
  }
  t->updateInnerOccupancy();
  return t;
}

static double wrap(double a) {
  a = std::fmod(a + M_PI, 2 * M_PI);
  if (a < 0) a += 2 * M_PI;
  return a - M_PI;
}

int main(int argc, char** argv) {
  if (argc < 8) {
    std::cerr << "usage: fcl_bench MAP QUERIES OUT discrete|continuous L W H [samples|step:M]\n";
    return 2;
  }
  std::string map = argv[1], qpath = argv[2], out = argv[3], mode = argv[4];
  double L = std::atof(argv[5]), W = std::atof(argv[6]), H = std::atof(argv[7]);
  int samples = 10;
  double step = 0.0;
  if (argc > 8) {
    if (std::strncmp(argv[8], "step:", 5) == 0)
      step = std::atof(argv[8] + 5);
    else
      samples = std::atoi(argv[8]);
  }
  bool cont = mode == "continuous";
  auto tree = load_map(map);
  auto geom = std::make_shared<fcl::OcTreed>(tree);
  auto box = std::make_shared<fcl::Boxd>(L, W, H);
  fcl::CollisionObjectd tree_obj(geom, fcl::Transform3d::Identity());

  std::ifstream in(qpath);
  std::vector<std::vector<double>> qs;
  std::vector<std::string> lines;
  std::string line;
  size_t want = cont ? 7 : 4;
  while (std::getline(in, line)) {
    auto h = line.find('#');
    std::string body = h == std::string::npos ? line : line.substr(0, h);
    std::istringstream ss(body);
    std::vector<double> v;
    double x;
    while (ss >> x) v.push_back(x);
    if (v.empty()) continue;
    if (v.size() != want) {
      std::cerr << "bad query line: " << line << "\n";
      return 2;
    }
    qs.push_back(v);
    lines.push_back(body);
  }
  std::vector<int> verdict(qs.size(), 0);
  double circ = 0.5 * std::hypot(L, W);
  long total_samples = 0;
  auto t0 = std::chrono::steady_clock::now();
  if (!cont) {
    fcl::CollisionObjectd box_obj(box, fcl::Transform3d::Identity());
    fcl::CollisionRequestd req;
    for (size_t n = 0; n < qs.size(); ++n) {
      auto& q = qs[n];
      fcl::Transform3d tf = fcl::Transform3d::Identity();
      tf.linear() = Eigen::AngleAxisd(q[3], Eigen::Vector3d::UnitZ()).toRotationMatrix();
      tf.translation() = Eigen::Vector3d(q[0], q[1], q[2]);
      box_obj.setTransform(tf);
      box_obj.computeAABB();
      fcl::CollisionResultd res;
      fcl::collide(&box_obj, &tree_obj, req, res);
      verdict[n] = res.isCollision() ? 1 : 0;
    }
  } else {
    for (size_t n = 0; n < qs.size(); ++n) {
      auto& q = qs[n];
      double dyaw = wrap(q[5] - q[2]);
      int ns = samples;
      if (step > 0) {
        double travel = std::hypot(q[3] - q[0], q[4] - q[1]) + std::fabs(dyaw) * circ;
        ns = std::max(2, (int)std::ceil(travel / step) + 1);
      }
      total_samples += ns;
      Eigen::Matrix3d R0 = Eigen::AngleAxisd(q[2], Eigen::Vector3d::UnitZ()).toRotationMatrix();
      Eigen::Matrix3d R1 = Eigen::AngleAxisd(q[2] + dyaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
      Eigen::Vector3d T0(q[0], q[1], q[6]), T1(q[3], q[4], q[6]);
      fcl::InterpMotion<double> m1(R0, T0, R1, T1, Eigen::Vector3d::Zero());
      fcl::InterpMotion<double> m2(Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero(), Eigen::Matrix3d::Identity(),
                            Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero());
      fcl::ContinuousCollisionRequestd req;
      req.num_max_iterations = ns;
      req.ccd_solver_type = fcl::CCDC_NAIVE;
      fcl::ContinuousCollisionResultd res;
      fcl::continuousCollide(box.get(), &m1, geom.get(), &m2, req, res);
      verdict[n] = res.is_collide ? 1 : 0;
    }
  }
  double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::ofstream o(out);
  o << "# fcl_bench " << map << " " << mode << " box " << L << " " << W << " " << H << "\n";
  long hits = 0;
  for (size_t n = 0; n < qs.size(); ++n) {
    o << lines[n] << " " << verdict[n] << "\n";
    hits += verdict[n];
  }
  std::printf("{\"peer\":\"fcl-0.7.0\",\"mode\":\"%s\",\"queries\":%zu,\"collisions\":%ld,\"check_seconds\":%.6f,"
              "\"queries_per_s\":%.1f,\"samples\":%ld}\n",
              mode.c_str(), qs.size(), hits, secs, qs.size() / secs, total_samples);
  return 0;
}
