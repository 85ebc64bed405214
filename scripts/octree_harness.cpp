// Reference harness for scripts/check-octree.sh and scripts/bench-octree.sh: inserts the
// scans of an OctoMap ScanGraph with liboctomap exactly as graph2tree does (same transform,
// same insertPointCloud call) and adds what graph2tree lacks: lazy evaluation and timing
// without file I/O.  Build: g++ -O2 -std=c++17 octree_harness.cpp -loctomap -loctomath
//
// usage: octree_harness -i IN.graph -res R [-m MAXRANGE] [-sensor MISS HIT]
//        [-clamping MIN MAX] [-discretize] [-lazy] [-repeat N] [-ot OUT.ot] [-bt OUT.bt]
// prints one JSON line (CPU time is what counts on a shared machine): {"cpu_seconds_min":..,"seconds_min":..,"seconds_median":..,"points":..,"tree_size":..}
#include <octomap/octomap.h>
#include <algorithm>
#include <chrono>
#include <ctime>
#include <cstdlib>
#include <cstring>
#include <iostream>
#include <string>
#include <vector>

using namespace octomap;

int main(int argc, char** argv) {
  std::string in, ot, bt;
  double res = 0.1, maxrange = -1.0;
  OcTree empty(0.1);
  double pmiss = empty.getProbMiss(), phit = empty.getProbHit();
  double cmin = empty.getClampingThresMin(), cmax = empty.getClampingThresMax();
  bool discretize = false, lazy = false;
  int repeat = 1;
  for (int a = 1; a < argc; ++a) {
    std::string s = argv[a];
    auto next = [&]() { if (a + 1 >= argc) { std::cerr << "missing value for " << s << "\n"; std::exit(2); } return std::string(argv[++a]); };
    if (s == "-i") in = next();
    else if (s == "-res") res = std::atof(next().c_str());
    else if (s == "-m") maxrange = std::atof(next().c_str());
    else if (s == "-sensor") { pmiss = std::atof(next().c_str()); phit = std::atof(next().c_str()); }
    else if (s == "-clamping") { cmin = std::atof(next().c_str()); cmax = std::atof(next().c_str()); }
    else if (s == "-discretize") discretize = true;
    else if (s == "-lazy") lazy = true;
    else if (s == "-repeat") repeat = std::atoi(next().c_str());
    else if (s == "-ot") ot = next();
    else if (s == "-bt") bt = next();
    else { std::cerr << "unknown option " << s << "\n"; return 2; }
  }
  if (in.empty()) { std::cerr << "-i required\n"; return 2; }
  ScanGraph graph;
  if (!graph.readBinary(in)) return 3;
  size_t points = 0;
  for (ScanGraph::iterator it = graph.begin(); it != graph.end(); ++it) {
    pose6d frame_origin = (*it)->pose;
    point3d sensor_origin = frame_origin.inv().transform((*it)->pose.trans());
    (*it)->scan->transform(frame_origin);
    point3d transformed = frame_origin.transform(sensor_origin);
    (*it)->pose = pose6d(transformed, octomath::Quaternion());
    points += (*it)->scan->size();
  }
  std::vector<double> times, cpu;
  OcTree* keep = nullptr;
  for (int r = 0; r < std::max(1, repeat); ++r) {
    OcTree* tree = new OcTree(res);
    tree->setClampingThresMin(cmin);
    tree->setClampingThresMax(cmax);
    tree->setProbHit(phit);
    tree->setProbMiss(pmiss);
    auto t0 = std::chrono::steady_clock::now();
    std::clock_t c0 = std::clock();
    for (ScanGraph::iterator it = graph.begin(); it != graph.end(); ++it)
      tree->insertPointCloud(*(*it)->scan, (*it)->pose.trans(), maxrange, lazy, discretize);
    if (lazy) { tree->updateInnerOccupancy(); tree->prune(); }
    std::clock_t c1 = std::clock();
    auto t1 = std::chrono::steady_clock::now();
    cpu.push_back(double(c1 - c0) / CLOCKS_PER_SEC);
    times.push_back(std::chrono::duration<double>(t1 - t0).count());
    delete keep;
    keep = tree;
  }
  if (!ot.empty()) keep->write(ot);
  size_t size_full = keep->size();
  size_t mem = keep->memoryUsage();
  if (!bt.empty()) keep->writeBinary(bt);
  std::sort(times.begin(), times.end());
  std::sort(cpu.begin(), cpu.end());
  std::cout << "{\"cpu_seconds_min\":" << cpu.front() << ",\"seconds_min\":" << times.front() << ",\"seconds_median\":" << times[times.size() / 2]
            << ",\"points\":" << points << ",\"tree_size\":" << size_full << ",\"memory_usage\":" << mem
            << "}" << std::endl;
  delete keep;
  return 0;
}
