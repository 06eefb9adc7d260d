// Integrate sylva's saved scans (`simulate --scans`) with OctoMap, using sylva's sensor model,
// and export the tree as a dense probability grid on sylva's grid (origin/res/shape of M.json).
//
//   octomap_map SCANS_DIR RES OX OY OZ NX NY NZ OUT.npy
//
// Prints one JSON line: {"scans","points","octomap_s","octomap_insertPointCloud_s"}.
//   octomap_s: like-for-like integration (ground returns as in sylva), computeRayKeys + key sets
//              + updateNode(lazy) + updateInnerOccupancy, file reading excluded.
//   octomap_insertPointCloud_s: stock insertPointCloud(cloud, origin) on non-ground points only
//              (defaults: no max range, lazy_eval=false, discretize=false), a separate tree.
//   octomap_insertPointCloud_all_s: the same on every point (ground returns become obstacles).
#include <octomap/octomap.h>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

using namespace octomap;

static void die(const std::string& m) { fprintf(stderr, "octomap_map: %s\n", m.c_str()); exit(1); }

// Minimal .npy reader: little-endian float32, C order, shape (N, 3) or (0,).
static std::vector<point3d> read_points(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) die(path + ": cannot open");
  char magic[8];
  f.read(magic, 8);
  if (!f || std::string(magic, 6) != "\x93NUMPY") die(path + ": not a .npy file");
  unsigned hlen;
  if (magic[6] == 1) { unsigned char b[2]; f.read((char*)b, 2); hlen = b[0] | b[1] << 8; }
  else { unsigned char b[4]; f.read((char*)b, 4); hlen = b[0] | b[1] << 8 | b[2] << 16 | (unsigned)b[3] << 24; }
  std::string h(hlen, ' ');
  f.read(&h[0], hlen);
  if (h.find("'<f4'") == std::string::npos || h.find("'fortran_order': False") == std::string::npos)
    die(path + ": expected '<f4' in C order: " + h);
  size_t s = h.find("'shape': (");
  if (s == std::string::npos) die(path + ": no shape");
  long n = 0, c = 0;
  if (sscanf(h.c_str() + s, "'shape': (%ld, %ld)", &n, &c) == 2) { if (c != 3) die(path + ": not (N, 3)"); }
  else if (n != 0) die(path + ": not (N, 3)");
  std::vector<float> d(n * 3);
  f.read((char*)d.data(), d.size() * 4);
  if (!f) die(path + ": truncated");
  std::vector<point3d> pts(n);
  for (long i = 0; i < n; ++i) pts[i] = point3d(d[3 * i], d[3 * i + 1], d[3 * i + 2]);
  return pts;
}

static void write_npy(const std::string& path, const long shape[3], const std::vector<float>& data) {
  std::ostringstream h;
  h << "{'descr': '<f4', 'fortran_order': False, 'shape': (" << shape[0] << ", " << shape[1] << ", " << shape[2] << "), }";
  std::string hs = h.str();
  while ((10 + hs.size() + 1) % 64) hs += ' ';
  hs += '\n';
  std::ofstream f(path, std::ios::binary);
  unsigned short hl = hs.size();
  f.write("\x93NUMPY\x01\x00", 8);
  f.write((const char*)&hl, 2);  // little-endian host (x86)
  f << hs;
  f.write((const char*)data.data(), data.size() * 4);
  if (!f) die(path + ": write failed");
}

static void set_model(OcTree& t) {
  t.setProbHit(0.7);
  t.setProbMiss(0.4);
  t.setClampingThresMin(0.12);
  t.setClampingThresMax(0.97);
  t.setOccupancyThres(0.5);
}

int main(int argc, char** argv) {
  if (argc != 10) die("usage: octomap_map SCANS_DIR RES OX OY OZ NX NY NZ OUT.npy");
  const std::string dir = argv[1];
  const double res = atof(argv[2]);
  const double org[3] = {atof(argv[3]), atof(argv[4]), atof(argv[5])};
  const long shape[3] = {atol(argv[6]), atol(argv[7]), atol(argv[8])};
  const float ground_z = 0.15f;

  std::vector<point3d> origins = read_points(dir + "/origins.npy");
  std::vector<std::vector<point3d>> scans;
  std::vector<Pointcloud> clouds;  // non-ground points, for the stock insertPointCloud
  long npoints = 0;
  for (size_t k = 0; k < origins.size(); ++k) {
    char name[32];
    snprintf(name, sizeof name, "/scan_%05zu.npy", k);
    scans.push_back(read_points(dir + name));
    npoints += scans.back().size();
    clouds.emplace_back();
    for (const point3d& p : scans.back()) if (p.z() >= ground_z) clouds.back().push_back(p);
  }

  // 1. Like-for-like: OctoMap's computeUpdate with sylva's ground returns.
  OcTree tree(res);
  set_model(tree);
  auto t0 = std::chrono::steady_clock::now();
  KeySet free_cells, occupied_cells;
  KeyRay ray;
  for (size_t k = 0; k < origins.size(); ++k) {
    free_cells.clear();
    occupied_cells.clear();
    const point3d& o = origins[k];
    for (const point3d& p : scans[k]) {
      if (tree.computeRayKeys(o, p, ray)) free_cells.insert(ray.begin(), ray.end());
      OcTreeKey end;
      if (tree.coordToKeyChecked(p, end)) (p.z() < ground_z ? free_cells : occupied_cells).insert(end);
    }
    for (auto it = free_cells.begin(); it != free_cells.end();)  // occupied wins, sets disjoint
      it = occupied_cells.count(*it) ? free_cells.erase(it) : std::next(it);
    for (const OcTreeKey& key : free_cells) tree.updateNode(key, false, true);
    for (const OcTreeKey& key : occupied_cells) tree.updateNode(key, true, true);
  }
  tree.updateInnerOccupancy();
  double octomap_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

  // 2. Stock insertPointCloud on the non-ground points (a second figure, not like-for-like).
  OcTree stock(res);
  set_model(stock);
  t0 = std::chrono::steady_clock::now();
  for (size_t k = 0; k < origins.size(); ++k) stock.insertPointCloud(clouds[k], origins[k]);
  double stock_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

  // 3. Stock insertPointCloud on all points (ground returns become obstacles): the plain
  //    "insertPointCloud on the same scans" figure.
  OcTree stock_all(res);
  set_model(stock_all);
  std::vector<Pointcloud> all(origins.size());
  for (size_t k = 0; k < origins.size(); ++k)
    for (const point3d& p : scans[k]) all[k].push_back(p);
  t0 = std::chrono::steady_clock::now();
  for (size_t k = 0; k < origins.size(); ++k) stock_all.insertPointCloud(all[k], origins[k]);
  double stock_all_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

  // Export onto sylva's grid. OctoMap key k covers [(k - 32768) res, (k - 32767) res); sylva's
  // cell i covers [origin + i res, origin + (i + 1) res). They coincide iff origin = n res, n an
  // integer, and then i = k - 32768 - n.
  long off[3];
  for (int a = 0; a < 3; ++a) {
    double n = std::round(org[a] / res);
    if (std::fabs(org[a] - n * res) > 1e-4 * res) die("grid origin is not a multiple of res");
    off[a] = (long)n + tree.coordToKey(0.5 * res);  // key of sylva's cell 0 (32768 + n)
  }
  std::vector<float> grid(shape[0] * shape[1] * shape[2], 0.5f);
  long outside = 0;
  const unsigned depth = tree.getTreeDepth();
  for (auto it = tree.begin_leafs(), end = tree.end_leafs(); it != end; ++it) {
    const unsigned size = 1u << (depth - it.getDepth());  // keys per axis covered by this leaf
    const OcTreeKey key = it.getKey();
    long lo[3];
    for (int a = 0; a < 3; ++a) lo[a] = (long)(key[a] & ~(size - 1)) - off[a];
    const float p = (float)it->getOccupancy();
    for (long x = lo[0]; x < lo[0] + size; ++x)
      for (long y = lo[1]; y < lo[1] + size; ++y)
        for (long z = lo[2]; z < lo[2] + size; ++z) {
          if (x < 0 || y < 0 || z < 0 || x >= shape[0] || y >= shape[1] || z >= shape[2]) { ++outside; continue; }
          grid[(x * shape[1] + y) * shape[2] + z] = p;
        }
  }
  if (outside) fprintf(stderr, "octomap_map: %ld voxels outside the grid\n", outside);
  write_npy(argv[9], shape, grid);
  printf("{\"scans\":%zu,\"points\":%ld,\"octomap_s\":%.6f,\"octomap_insertPointCloud_s\":%.6f,\"octomap_insertPointCloud_all_s\":%.6f,\"leafs\":%zu}\n",
         origins.size(), npoints, octomap_s, stock_s, stock_all_s, tree.getNumLeafNodes());
  return 0;
}
