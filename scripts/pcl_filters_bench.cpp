// PCL 1.13 side of scripts/bench-filters.sh: times VoxelGrid, StatisticalOutlierRemoval and
// SACSegmentation (perpendicular plane) on one PCD file and prints one JSON line per case:
// {"lib":"pcl","case":...,"ms_median":...,"ms_min":...,"out":...}
// Build: g++ -O2 -std=c++17 pcl_filters_bench.cpp $(pkg-config --cflags --libs pcl_io pcl_filters pcl_segmentation pcl_sample_consensus)
#include <pcl/filters/statistical_outlier_removal.h>
#include <pcl/filters/voxel_grid.h>
#include <pcl/io/pcd_io.h>
#include <pcl/point_types.h>
#include <pcl/sample_consensus/method_types.h>
#include <pcl/sample_consensus/model_types.h>
#include <pcl/segmentation/sac_segmentation.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <string>
#include <vector>

using Cloud = pcl::PointCloud<pcl::PointXYZ>;

static void timeit(const std::string &name, int reps, const std::function<size_t()> &f) {
  std::vector<double> ms;
  size_t out = 0;
  for (int i = 0; i < reps; ++i) {
    auto t0 = std::chrono::steady_clock::now();
    out = f();
    auto t1 = std::chrono::steady_clock::now();
    ms.push_back(std::chrono::duration<double, std::milli>(t1 - t0).count());
  }
  std::sort(ms.begin(), ms.end());
  std::printf("{\"lib\":\"pcl\",\"case\":\"%s\",\"ms_median\":%.3f,\"ms_min\":%.3f,\"out\":%zu}\n",
              name.c_str(), ms[ms.size() / 2], ms[0], out);
  std::fflush(stdout);
}

static void write_idx(const std::string &path, const std::vector<int> &idx) {
  FILE *f = std::fopen(path.c_str(), "w");
  if (!f) std::exit(1);
  for (int i : idx) std::fprintf(f, "%d\n", i);
  std::fclose(f);
}

// `dump CLOUD OUTDIR`: PCL's outputs for scripts/check-filters.sh.
static int dump(Cloud::Ptr cloud, const std::string &dir) {
  pcl::console::setVerbosityLevel(pcl::console::L_ERROR);
  for (float leaf : {0.05f, 0.2f}) {
    Cloud out;
    pcl::VoxelGrid<pcl::PointXYZ> vg;
    vg.setInputCloud(cloud);
    vg.setLeafSize(leaf, leaf, leaf);
    vg.filter(out);
    pcl::io::savePCDFileBinary(dir + "/voxel_" + std::to_string(leaf).substr(0, 4) + ".pcd", out);
  }
  {
    pcl::StatisticalOutlierRemoval<pcl::PointXYZ> sor;
    sor.setInputCloud(cloud);
    sor.setMeanK(50);
    sor.setStddevMulThresh(0.55);
    pcl::Indices kept;
    sor.filter(kept);
    write_idx(dir + "/sor_k50_s0.55.idx.txt", kept);
  }
  for (double eps : {0.1, 0.0}) {
    pcl::SACSegmentation<pcl::PointXYZ> seg;
    seg.setOptimizeCoefficients(true);
    seg.setModelType(eps > 0 ? pcl::SACMODEL_PERPENDICULAR_PLANE : pcl::SACMODEL_PLANE);
    seg.setMethodType(pcl::SAC_RANSAC);
    seg.setDistanceThreshold(0.3);
    seg.setMaxIterations(1000);
    seg.setAxis(Eigen::Vector3f(0, 0, 1));
    seg.setEpsAngle(eps);
    seg.setInputCloud(cloud);
    pcl::PointIndices inl;
    pcl::ModelCoefficients coef;
    seg.segment(inl, coef);
    write_idx(dir + (eps > 0 ? "/sacperp_d0.3_e0.1.idx.txt" : "/sacplane_d0.3.idx.txt"), inl.indices);
  }
  return 0;
}

int main(int argc, char **argv) {
  if (argc < 3) {
    std::fprintf(stderr, "usage: %s CLOUD.pcd REPS | %s dump CLOUD.pcd OUTDIR\n", argv[0], argv[0]);
    return 2;
  }
  Cloud::Ptr cloud(new Cloud);
  if (std::string(argv[1]) == "dump") {
    if (argc < 4 || pcl::io::loadPCDFile(argv[2], *cloud) != 0) return 1;
    return dump(cloud, argv[3]);
  }
  if (pcl::io::loadPCDFile(argv[1], *cloud) != 0) return 1;
  const int reps = std::atoi(argv[2]);
  pcl::console::setVerbosityLevel(pcl::console::L_ERROR);
  for (float leaf : {0.05f, 0.2f}) {
    timeit("voxel_" + std::to_string(leaf).substr(0, 4), reps, [&] {
      Cloud out;
      pcl::VoxelGrid<pcl::PointXYZ> vg;
      vg.setInputCloud(cloud);
      vg.setLeafSize(leaf, leaf, leaf);
      vg.filter(out);
      return out.size();
    });
  }
  timeit("sor_k50_s0.55", reps, [&] {
    Cloud out;
    pcl::StatisticalOutlierRemoval<pcl::PointXYZ> sor;
    sor.setInputCloud(cloud);
    sor.setMeanK(50);
    sor.setStddevMulThresh(0.55);
    sor.filter(out);
    return out.size();
  });
  for (double eps : {0.1, 0.0}) {
    timeit(eps > 0 ? "sacperp_d0.3_e0.1" : "sacplane_d0.3", reps, [&] {
      pcl::SACSegmentation<pcl::PointXYZ> seg;
      seg.setOptimizeCoefficients(true);
      seg.setModelType(eps > 0 ? pcl::SACMODEL_PERPENDICULAR_PLANE : pcl::SACMODEL_PLANE);
      seg.setMethodType(pcl::SAC_RANSAC);
      seg.setDistanceThreshold(0.3);
      seg.setMaxIterations(1000);
      seg.setAxis(Eigen::Vector3f(0, 0, 1));
      seg.setEpsAngle(eps);
      seg.setInputCloud(cloud);
      pcl::PointIndices inl;
      pcl::ModelCoefficients coef;
      seg.segment(inl, coef);
      return inl.indices.size();
    });
  }
  return 0;
}
