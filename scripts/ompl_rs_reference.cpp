// Reference lengths for lidarnav-planning's Reeds–Shepp test: OMPL 1.5's (Debian libompl-dev)
// ReedsSheppStateSpace::distance on seeded random pose pairs.
//
//   g++ -O2 -std=c++17 -I/usr/include/eigen3 -I/usr/include/ompl-1.5 scripts/ompl_rs_reference.cpp \
//       -o /tmp/ompl_rs_reference -lompl && /tmp/ompl_rs_reference 1000 > test-data/planning/reeds_shepp_ompl.txt
//
// Prints lines `x0 y0 yaw0 x1 y1 yaw1 radius length`.
#include <ompl/base/ScopedState.h>
#include <ompl/base/spaces/ReedsSheppStateSpace.h>

#include <cstdio>
#include <cstdlib>
#include <random>

namespace ob = ompl::base;

int main(int argc, char** argv) {
  int n = argc > 1 ? std::atoi(argv[1]) : 1000;
  std::mt19937_64 rng(19);
  std::uniform_real_distribution<double> pos(-6.0, 6.0), yaw(-M_PI, M_PI), rad(0.2, 2.0);
  std::printf("# x0 y0 yaw0 x1 y1 yaw1 radius length (OMPL 1.5 ReedsSheppStateSpace::distance)\n");
  for (int k = 0; k < n; ++k) {
    double r = k % 4 == 0 ? 0.5542562584220407 : rad(rng);
    auto space = std::make_shared<ob::ReedsSheppStateSpace>(r);
    ob::ScopedState<ob::SE2StateSpace> a(space), b(space);
    // a quarter of the pairs close together, where the cusp words win
    double scale = k % 2 == 0 ? 0.25 : 1.0;
    a->setXY(pos(rng) * scale, pos(rng) * scale);
    a->setYaw(yaw(rng));
    b->setXY(pos(rng) * scale, pos(rng) * scale);
    b->setYaw(yaw(rng));
    std::printf("%.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g\n", a->getX(), a->getY(), a->getYaw(), b->getX(),
                b->getY(), b->getYaw(), r, space->distance(a.get(), b.get()));
  }
  return 0;
}
