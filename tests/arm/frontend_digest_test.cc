// The stereo front end's whole output on fixed real pairs, written as text so that two builds
// (x86-64 and aarch64 under qemu, toolchain/test-arm.sh) can be compared field by field: the
// integer kernels (FAST, pyramid, descriptors, SAD) must agree bit for bit on every instruction
// set; the float parts (sub-pixel offsets, angles, right x, depths) within kFloatTolerance, the
// differences counted and the largest reported (GCC contracts a·b + c into one fused
// multiply-add where the target has one: aarch64, and x86's AVX-512 build, so a few dozen
// floats differ in their last bits, a right-image x by up to 7e-4 px through its SAD parabola).
//   FATHOM_FRONTEND_DUMP=FILE       where to write this build's output (default: none)
//   FATHOM_FRONTEND_REFERENCE=FILE  another build's output to compare with (default: skip);
//                                   the summary also goes to the dump's name + ".against"
#include "slam/feature/stereo_front_end.h"

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

namespace fathom {
namespace {

const std::string kOpenCvData = "/usr/share/doc/opencv-doc/examples/data/";
const std::string kSkimageData = "/usr/lib/python3/dist-packages/skimage/data/";
// Pixels, radians, metres: far below anything the tracker could notice.
constexpr double kFloatTolerance = 1e-3;

struct Pair {
  std::string name;
  cv::Mat left, right;
};

// Aloe at full size and at the two sizes of the figures (752×480, 1280×1024: the 6/5
// resampler, FAST at every level and both threshold strategies), and motorcycle.
std::vector<Pair> LoadPairs() {
  std::vector<Pair> pairs;
  const cv::Mat aloe_l = cv::imread(kOpenCvData + "aloeL.jpg", cv::IMREAD_GRAYSCALE);
  const cv::Mat aloe_r = cv::imread(kOpenCvData + "aloeR.jpg", cv::IMREAD_GRAYSCALE);
  if (!aloe_l.empty() && !aloe_r.empty()) {
    pairs.push_back({"aloe", aloe_l, aloe_r});
    for (const cv::Size size : {cv::Size(752, 480), cv::Size(1280, 1024)}) {
      Pair p{"aloe_" + std::to_string(size.width), {}, {}};
      cv::resize(aloe_l, p.left, size, 0, 0, cv::INTER_AREA);
      cv::resize(aloe_r, p.right, size, 0, 0, cv::INTER_AREA);
      pairs.push_back(p);
    }
  }
  const cv::Mat moto_l = cv::imread(kSkimageData + "motorcycle_left.png", cv::IMREAD_GRAYSCALE);
  const cv::Mat moto_r = cv::imread(kSkimageData + "motorcycle_right.png", cv::IMREAD_GRAYSCALE);
  if (!moto_l.empty() && !moto_r.empty()) pairs.push_back({"motorcycle", moto_l, moto_r});
  return pairs;
}

// %.9g prints a float so that reading it back gives the same bits.
void WriteKeypoints(char side, const OrbFeatures& f, std::ostream& out) {
  char line[256];
  for (int i = 0; i < f.size(); ++i) {
    const Keypoint& k = f.keypoints[i];
    std::snprintf(line, sizeof(line), "%c %d %d %.9g %.9g %.9g %.9g ", side, i, k.level, k.x, k.y,
                  k.angle_rad, k.response);
    out << line;
    for (const uint8_t b : f.descriptors[i]) {
      std::snprintf(line, sizeof(line), "%02x", b);
      out << line;
    }
    out << '\n';
  }
}

// One text dump of every pair's features and matches.
std::string RunFrontEnd(const std::vector<Pair>& pairs) {
  std::ostringstream out;
  for (const Pair& pair : pairs) {
    StereoMatcherOptions options;
    options.min_depth_m = 1.0 / 255.0;  // geometry {1, 1}: depth = 1 / disparity
    StereoFrontEnd front_end(OrbOptions{}, StereoGeometry{1.0, 1.0, 0.0}, options, false);
    StereoFeatures frame;
    front_end.Process(pair.left, pair.right, &frame);
    out << "pair " << pair.name << ' ' << pair.left.cols << 'x' << pair.left.rows << ' '
        << frame.left.size() << ' ' << frame.right.size() << ' ' << frame.num_matched << '\n';
    WriteKeypoints('L', frame.left, out);
    WriteKeypoints('R', frame.right, out);
    char line[128];
    for (int i = 0; i < frame.left.size(); ++i) {
      if (frame.right_index[i] < 0) continue;
      std::snprintf(line, sizeof(line), "M %d %d %.9g %.9g\n", i, frame.right_index[i],
                    frame.right_x[i], frame.depth[i]);
      out << line;
    }
  }
  return out.str();
}

std::vector<std::string> Lines(const std::string& text) {
  std::vector<std::string> lines;
  std::istringstream in(text);
  for (std::string line; std::getline(in, line);) lines.push_back(line);
  return lines;
}

std::vector<std::string> Fields(const std::string& line) {
  std::vector<std::string> fields;
  std::istringstream in(line);
  for (std::string f; in >> f;) fields.push_back(f);
  return fields;
}

class FrontEndDigestTest : public ::testing::Test {
 protected:
  void SetUp() override {
    pairs_ = LoadPairs();
    if (pairs_.size() < 4) GTEST_SKIP() << "opencv-doc or python3-skimage images missing";
  }
  std::vector<Pair> pairs_;
};

// The dump is the same on a second run (no state between calls), has features and matches on
// every pair, and is written out for the other architecture's run.
TEST_F(FrontEndDigestTest, SameOutputTwiceAndWritten) {
  const std::string dump = RunFrontEnd(pairs_);
  EXPECT_EQ(dump, RunFrontEnd(pairs_));
  for (const std::string& line : Lines(dump)) {
    if (line.rfind("pair ", 0) != 0) continue;
    const std::vector<std::string> f = Fields(line);
    ASSERT_EQ(f.size(), 6u) << line;
    EXPECT_GT(std::stoi(f[3]), 500) << line;
    EXPECT_GT(std::stoi(f[5]), 200) << line;
  }
  if (const char* path = std::getenv("FATHOM_FRONTEND_DUMP")) {
    std::ofstream(path) << dump;
    std::printf("front end dump written to %s (%zu lines)\n", path, Lines(dump).size());
  }
}

// Field by field against another build's dump: the same features, levels, descriptors and
// matches, every float within kFloatTolerance; how many floats differ at all, and by how much.
TEST_F(FrontEndDigestTest, MatchesReferenceDump) {
  const char* path = std::getenv("FATHOM_FRONTEND_REFERENCE");
  if (path == nullptr) GTEST_SKIP() << "FATHOM_FRONTEND_REFERENCE not set";
  std::ifstream in(path);
  ASSERT_TRUE(in) << path << ": cannot read";
  const std::vector<std::string> ref = Lines(std::string(std::istreambuf_iterator<char>(in), {}));
  const std::vector<std::string> own = Lines(RunFrontEnd(pairs_));
  ASSERT_EQ(ref.size(), own.size()) << "different numbers of features or matches";
  int lines_differing = 0, ints_differing = 0, floats_differing = 0;
  double max_float_diff = 0.0;
  for (size_t i = 0; i < ref.size(); ++i) {
    if (ref[i] == own[i]) continue;
    ++lines_differing;
    const std::vector<std::string> a = Fields(ref[i]), b = Fields(own[i]);
    if (a.size() != b.size() || a[0] != b[0]) {
      ADD_FAILURE() << "line " << i + 1 << ": " << ref[i] << " vs " << own[i];
      continue;
    }
    for (size_t j = 1; j < a.size(); ++j) {
      if (a[j] == b[j]) continue;
      const bool is_float = a[0] != "pair" && (a[0] == "M" ? j >= 3 : (j >= 3 && j <= 6));
      if (!is_float) {
        if (++ints_differing <= 10)
          ADD_FAILURE() << "line " << i + 1 << ": " << ref[i] << " vs " << own[i];
        continue;
      }
      ++floats_differing;
      max_float_diff = std::max(max_float_diff, std::fabs(std::stod(a[j]) - std::stod(b[j])));
    }
  }
  char summary[512];
  std::snprintf(summary, sizeof(summary),
                "against %s: %zu lines, %d differ; %d integer/descriptor fields and %d floats "
                "differ, largest float difference %.3g\n",
                path, ref.size(), lines_differing, ints_differing, floats_differing,
                max_float_diff);
  std::printf("%s", summary);
  // Beside this build's dump, for toolchain/test-arm.sh (ctest shows no output of a pass).
  if (const char* dump = std::getenv("FATHOM_FRONTEND_DUMP")) {
    std::ofstream(std::string(dump) + ".against") << summary;
  }
  EXPECT_EQ(ints_differing, 0);
  EXPECT_LE(max_float_diff, kFloatTolerance) << floats_differing << " floats differ";
}

}  // namespace
}  // namespace fathom
