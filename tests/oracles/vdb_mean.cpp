// The OpenVDB library's own box filter, as an independent check of seisocc's box occlusion.
//
//   vdb_mean FILE.vdb INPUT_GRID REFERENCE_GRID R
//
// Reads INPUT_GRID (the exported visibility), runs openvdb::tools::Filter<FloatGrid>::mean(R)
// on it (a (2R+1)^3 box mean; outside the active voxels the background 0 counts, as with
// seisocc's --boundary zero), and compares the result with REFERENCE_GRID (seisocc's occlusion)
// at every active voxel of either. Prints one JSON object; exits 1 when a voxel is active in
// one grid and not the other.
#include <openvdb/openvdb.h>
#include <openvdb/io/File.h>
#include <openvdb/tools/Filter.h>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>

int main(int argc, char** argv)
{
    if (argc != 5) {
        std::fprintf(stderr, "usage: %s FILE.vdb INPUT_GRID REFERENCE_GRID R\n", argv[0]);
        return 2;
    }
    openvdb::initialize();
    openvdb::io::File file(argv[1]);
    file.open();
    auto input = openvdb::gridPtrCast<openvdb::FloatGrid>(file.readGrid(argv[2]));
    auto reference = openvdb::gridPtrCast<openvdb::FloatGrid>(file.readGrid(argv[3]));
    file.close();
    if (!input || !reference) {
        std::fprintf(stderr, "grids %s and %s must be FloatGrids\n", argv[2], argv[3]);
        return 2;
    }
    const int r = std::atoi(argv[4]);
    input->tree().voxelizeActiveTiles();
    openvdb::tools::Filter<openvdb::FloatGrid> filter(*input);
    filter.mean(r, 1);

    auto filtered = input->getConstAccessor();
    auto ref = reference->getConstAccessor();
    double worst = 0.0;
    long long compared = 0, mismatched_activity = 0;
    openvdb::Coord worst_at;
    for (auto it = reference->cbeginValueOn(); it; ++it) {
        const openvdb::CoordBBox box = it.getBoundingBox();
        for (auto c = box.begin(); c; ++c) {
            if (!filtered.isValueOn(*c)) { ++mismatched_activity; continue; }
            const double d = std::fabs(double(filtered.getValue(*c)) - double(*it));
            if (d > worst) { worst = d; worst_at = *c; }
            ++compared;
        }
    }
    for (auto it = input->cbeginValueOn(); it; ++it) {
        if (!ref.isValueOn(it.getCoord())) ++mismatched_activity;
    }
    std::printf("{\"radius\": %d, \"compared\": %lld, \"mismatched_activity\": %lld, \"max_abs_diff\": %.9g, "
                "\"worst_at\": [%d, %d, %d], \"openvdb\": \"%s\"}\n",
        r, compared, mismatched_activity, worst, worst_at.x(), worst_at.y(), worst_at.z(),
        openvdb::getLibraryAbiVersionString());
    return mismatched_activity == 0 ? 0 : 1;
}
