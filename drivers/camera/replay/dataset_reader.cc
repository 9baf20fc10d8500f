// DatasetReader: the frame list, timestamps and calibration of a recorded stereo dataset folder.
#include "drivers/camera/replay/dataset_reader.h"

#include "slam/camera/rig_io.h"

#include <fcntl.h>
#include <opencv2/imgcodecs.hpp>
#include <spdlog/spdlog.h>
#include <sys/stat.h>
#include <unistd.h>
#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <optional>
#include <sstream>

namespace fathom {
namespace {

namespace fs = std::filesystem;

// How many missing files are named one by one before the rest are only counted.
constexpr int kMissingWarningsNamed = 10;

bool SetError(std::string* error, std::string message) {
  if (error != nullptr) *error = std::move(message);
  return false;
}

std::string_view Trim(std::string_view text) {
  while (!text.empty() && (text.front() == ' ' || text.front() == '\t')) text.remove_prefix(1);
  while (!text.empty() && (text.back() == ' ' || text.back() == '\t' || text.back() == '\r')) {
    text.remove_suffix(1);
  }
  return text;
}

// The Bayer pattern of a folder rendered by `fathom render --format BayerRG8`: its images are
// the raw mosaics as grey PNGs (as a colour camera delivers them), and only render.yaml, beside
// mav0/ or one level up, says so. kMono8 when there is no such file or it has no top-level
// pixel_format. The file is read as YAML (quoted values, trailing comments, any key order); a
// file that is not a YAML map, or a pixel_format that is not a string naming Mono8 or a Bayer
// 8-bit format, is an error naming the file and the key.
bool ReadRenderedPixelFormat(const fs::path& root, PixelFormat* format, std::string* error) {
  *format = PixelFormat::kMono8;
  std::error_code ec;
  fs::path file = root / "render.yaml";
  if (!fs::is_regular_file(file, ec)) file = root.parent_path() / "render.yaml";
  if (!fs::is_regular_file(file, ec)) return true;
  YAML::Node doc;
  try {
    doc = YAML::LoadFile(file.string());
  } catch (const YAML::Exception& e) {
    return SetError(error, file.string() + ": not valid YAML (" + e.what() + ").");
  }
  if (doc.IsNull()) return true;
  if (!doc.IsMap()) return SetError(error, file.string() + ": expected a YAML map of keys.");
  const YAML::Node node = doc["pixel_format"];
  if (!node) return true;
  const std::string expected =
      ": pixel_format: expected Mono8 or a Bayer 8-bit format (BayerRG8, BayerGR8, BayerGB8, "
      "BayerBG8), got ";
  if (!node.IsScalar()) return SetError(error, file.string() + expected + "a list or map.");
  const std::string name = node.Scalar();
  PixelFormat parsed;
  if (!ParsePixelFormat(name, &parsed) || (parsed != PixelFormat::kMono8 && !IsBayer(parsed))) {
    return SetError(error, file.string() + expected + "'" + name + "'.");
  }
  *format = parsed;
  return true;
}

struct CsvRow {
  int64_t time_ns;
  std::string file;
};

// True when `name` is a relative path that stays inside the folder it is joined to.
bool StaysInside(const std::string& name) {
  const fs::path path(name);
  if (path.is_absolute() || path.has_root_name() || path.has_root_directory()) return false;
  for (const fs::path& part : path) {
    if (part == "..") return false;
  }
  return true;
}

// EuRoC's camN/data.csv: "#timestamp [ns],filename" then one "t,name.png" row per image.
bool ReadEurocCsv(const std::string& csv, std::vector<CsvRow>* rows, std::string* error) {
  std::ifstream in(csv);
  if (!in) return SetError(error, csv + ": cannot open the file for reading.");
  std::string line;
  int number = 0;
  while (std::getline(in, line)) {
    ++number;
    const std::string_view text = Trim(line);
    if (text.empty() || text.front() == '#') continue;
    const size_t comma = text.find(',');
    int64_t t = 0;
    const std::string_view stamp =
        comma == std::string_view::npos ? text : Trim(text.substr(0, comma));
    const auto parsed = std::from_chars(stamp.data(), stamp.data() + stamp.size(), t);
    const std::string_view file =
        comma == std::string_view::npos ? std::string_view() : Trim(text.substr(comma + 1));
    if (parsed.ec != std::errc() || parsed.ptr != stamp.data() + stamp.size() || file.empty()) {
      return SetError(error, csv + ": line " + std::to_string(number) +
                                 ": expected \"timestamp [ns],filename\", got \"" +
                                 std::string(text) + "\".");
    }
    if (!StaysInside(std::string(file))) {
      return SetError(error, csv + ": line " + std::to_string(number) + ": filename \"" +
                                 std::string(file) +
                                 "\" leaves the data/ folder beside data.csv, expected a file "
                                 "name inside it (no \"..\", not an absolute path).");
    }
    rows->push_back({t, std::string(file)});
  }
  return true;
}

// KITTI's calib.txt: "P0: 12 numbers" ... The 3×4 projection matrices of the rectified cameras.
bool ReadKittiCalib(const std::string& path, int width, int height, RigCalibration* rig,
                    std::string* error) {
  std::ifstream in(path);
  if (!in) return SetError(error, path + ": cannot open the file for reading.");
  // The odometry devkit's calib.txt: P0..P3 (grey left, grey right, colour left, colour right)
  // and Tr (velodyne to cam0), 12 numbers each; only P0 and P1 are used.
  static constexpr const char* kKeys[] = {"P0", "P1", "P2", "P3", "Tr"};
  double p[5][12] = {};
  bool found[5] = {};
  std::string line;
  int number = 0;
  while (std::getline(in, line)) {
    ++number;
    const std::string_view text = Trim(line);
    if (text.empty()) continue;
    const size_t colon = text.find(':');
    const std::string key(text.substr(0, colon));
    int k = 0;
    while (k < 5 && key != kKeys[k]) ++k;
    if (colon == std::string_view::npos || k == 5) {
      return SetError(error, path + ": line " + std::to_string(number) + ": unknown key \"" + key +
                                 "\", expected P0:, P1:, P2:, P3: or Tr: followed by 12 "
                                 "numbers (KITTI odometry calib.txt).");
    }
    std::istringstream values{std::string(text.substr(colon + 1))};
    int n = 0;
    while (n < 12 && values >> p[k][n]) ++n;
    std::string extra;
    if (n != 12 || (values >> extra)) {
      return SetError(error, path + ": line " + std::to_string(number) + ": " + key +
                                 ": expected 12 numbers (a 3x4 matrix).");
    }
    found[k] = true;
  }
  for (int k = 0; k < 2; ++k) {
    if (!found[k]) {
      return SetError(error, path + ": P" + std::to_string(k) + ": missing, expected \"P" +
                                 std::to_string(k) + ": <12 numbers>\".");
    }
    if (!(p[k][0] > 0.0) || !(p[k][5] > 0.0)) {
      return SetError(error, path + ": P" + std::to_string(k) +
                                 ": expected positive focal lengths in entries 0 and 5.");
    }
  }
  for (int k = 0; k < 2; ++k) {
    rig->cameras[k] = CameraModel::Pinhole(width, height, p[k][0], p[k][5], p[k][2], p[k][6]);
  }
  // P_k = K_k [I | t_k] for rectified cameras; relative to cam0, cam1 sits at t1 − t0.
  auto translation = [&](int k) {
    const double tz = p[k][11];
    return Eigen::Vector3d((p[k][3] - p[k][2] * tz) / p[k][0], (p[k][7] - p[k][6] * tz) / p[k][5],
                           tz);
  };
  rig->cam1_from_cam0 = Rigid3d(Eigen::Quaterniond::Identity(), translation(1) - translation(0));
  return true;
}

}  // namespace

std::string_view DatasetFormatName(DatasetFormat format) {
  switch (format) {
    case DatasetFormat::kEuroc:
      return "EuRoC/ASL";
    case DatasetFormat::kKitti:
      return "KITTI odometry";
    case DatasetFormat::kSurvey:
      return "fathom survey";
  }
  return "?";
}

bool DatasetReader::Open(const std::string& path, std::string* error) {
  *this = DatasetReader();
  path_ = path;
  std::error_code ec;
  if (!fs::is_directory(path, ec)) {
    return SetError(error, path + ": no such dataset folder.");
  }
  const fs::path root(path);
  bool ok = false;
  if (fs::is_regular_file(root / "mav0" / "cam0" / "data.csv", ec)) {
    ok = OpenEuroc((root / "mav0").string(), error);
  } else if (fs::is_regular_file(root / "cam0" / "data.csv", ec)) {
    ok = OpenEuroc(root.string(), error);
  } else if (fs::is_directory(root / "image_0", ec) && fs::is_directory(root / "image_1", ec) &&
             fs::is_regular_file(root / "times.txt", ec)) {
    ok = OpenKitti(root.string(), error);
  } else if (fs::is_regular_file(root / "calibration.yaml", ec) &&
             fs::is_directory(root / "images" / "left", ec) &&
             fs::is_directory(root / "images" / "right", ec)) {
    ok = OpenSurvey(root.string(), error);
  } else {
    return SetError(error, path +
                               ": not a dataset folder, expected an EuRoC/ASL folder "
                               "(mav0/cam0/data.csv, mav0/cam1/data.csv), a KITTI odometry "
                               "sequence (image_0/, image_1/, times.txt) or a fathom survey "
                               "folder (calibration.yaml, images/left/, images/right/).");
  }
  if (!ok) return false;
  if (skipped_missing_ > kMissingWarningsNamed) {
    spdlog::warn("{}: {} listed pairs in all are missing on disk and skipped", path,
                 skipped_missing_);
  }
  if (skipped_unpaired_ > 0) {
    spdlog::warn("{}: {} images have no partner at the same time in the other camera; skipped",
                 path, skipped_unpaired_);
  }
  if (frames_.empty()) {
    return SetError(error, path + ": no stereo pairs to replay (" +
                               std::to_string(skipped_missing_) + " missing on disk, " +
                               std::to_string(skipped_unpaired_) + " unpaired).");
  }
  // The first pair sets the image size and layout every other pair must have.
  const cv::Mat first = cv::imread(frames_[0].left_path, cv::IMREAD_UNCHANGED);
  if (first.empty()) {
    return SetError(error, frames_[0].left_path + ": cannot decode the image.");
  }
  if (first.depth() != CV_8U || (first.channels() != 1 && first.channels() != 3)) {
    return SetError(error, frames_[0].left_path + ": expected an 8-bit grey or colour image, got " +
                               std::to_string(first.channels()) + " channels of " +
                               std::to_string(first.elemSize1() * 8) + " bits.");
  }
  width_ = first.cols;
  height_ = first.rows;
  pixel_format_ = first.channels() == 1 ? PixelFormat::kMono8 : PixelFormat::kBgr8;
  if (first.channels() == 1 && format_ == DatasetFormat::kEuroc &&
      !ReadRenderedPixelFormat(root, &pixel_format_, error)) {
    return false;
  }
  if (format_ == DatasetFormat::kKitti && has_calibration_) {
    for (CameraModel& c : calibration_.cameras) {
      c.width = width_;
      c.height = height_;
    }
  }
  return true;
}

bool DatasetReader::OpenEuroc(const std::string& mav0, std::string* error) {
  format_ = DatasetFormat::kEuroc;
  const fs::path root(mav0);
  std::vector<CsvRow> rows[2];
  for (int k = 0; k < 2; ++k) {
    const fs::path csv = root / ("cam" + std::to_string(k)) / "data.csv";
    if (!fs::is_regular_file(csv)) {
      return SetError(error, path_ + ": " + csv.string() +
                                 " is missing, expected the cam1 image list beside cam0's.");
    }
    if (!ReadEurocCsv(csv.string(), &rows[k], error)) return false;
    std::stable_sort(rows[k].begin(), rows[k].end(),
                     [](const CsvRow& a, const CsvRow& b) { return a.time_ns < b.time_ns; });
  }
  size_t j = 0;
  for (const CsvRow& left : rows[0]) {
    while (j < rows[1].size() && rows[1][j].time_ns < left.time_ns - kPairToleranceNs) {
      ++skipped_unpaired_;
      ++j;
    }
    if (j == rows[1].size() || std::llabs(rows[1][j].time_ns - left.time_ns) > kPairToleranceNs) {
      ++skipped_unpaired_;
      continue;
    }
    DatasetFrame frame;
    frame.time_ns = left.time_ns;
    frame.left_path = (root / "cam0" / "data" / left.file).string();
    frame.right_path = (root / "cam1" / "data" / rows[1][j].file).string();
    ++j;
    std::error_code ec;
    for (const std::string* file : {&frame.left_path, &frame.right_path}) {
      if (!fs::is_regular_file(*file, ec)) {
        if (++skipped_missing_ <= kMissingWarningsNamed) {
          spdlog::warn("{}: listed but missing on disk; pair at t = {} ns skipped", *file,
                       frame.time_ns);
        }
        frame.time_ns = -1;
        break;
      }
    }
    if (frame.time_ns != -1) frames_.push_back(std::move(frame));
  }
  skipped_unpaired_ += static_cast<int>(rows[1].size() - std::min(j, rows[1].size()));
  for (const CsvRow& row : rows[0]) listed_times_ns_.push_back(row.time_ns);
  return ReadEurocCalibration(mav0, error);
}

// EuRoC's camN/sensor.yaml pair, or TUM-VI's dso/camchain.yaml beside mav0/; then the ground
// truth, in cam0's frame through cam0's body_from_cam (T_BS, or TUM-VI's T_cam_imu inverted).
bool DatasetReader::ReadEurocCalibration(const std::string& mav0, std::string* error) {
  fs::path root(mav0);
  if (root.filename().empty()) root = root.parent_path();  // "mav0/"
  const fs::path sensor0 = root / "cam0" / "sensor.yaml", sensor1 = root / "cam1" / "sensor.yaml";
  const fs::path camchain = root.parent_path() / "dso" / "camchain.yaml";
  std::error_code ec;
  Rigid3d body_from_cam0;
  bool has_body = false;
  if (fs::is_regular_file(sensor0, ec) && fs::is_regular_file(sensor1, ec)) {
    if (!ImportEurocRig(sensor0.string(), sensor1.string(), &calibration_, error)) return false;
    EurocCamera cam0;
    if (!ReadEurocSensorYaml(sensor0.string(), &cam0, error)) return false;
    body_from_cam0 = cam0.body_from_cam;
    has_calibration_ = has_body = true;
  } else if (fs::is_regular_file(camchain, ec)) {
    std::optional<Rigid3d> cam0_from_imu;
    if (!ImportKalibrCamchain(camchain.string(), &calibration_, error, &cam0_from_imu)) {
      return false;
    }
    has_calibration_ = true;
    if (cam0_from_imu) {
      body_from_cam0 = cam0_from_imu->Inverse();
      has_body = true;
    }
  } else {
    spdlog::warn(
        "{}: no cam0/sensor.yaml and cam1/sensor.yaml (nor TUM-VI's dso/camchain.yaml); "
        "the dataset has no calibration",
        path_);
  }
  bool found = false;
  if (!ReadEurocGroundTruth(root.string(), body_from_cam0, &ground_truth_, &found, error)) {
    return false;
  }
  if (found && !has_body) {
    spdlog::warn(
        "{}: no body-to-cam0 transform (cam0/sensor.yaml T_BS); {} taken as cam0's own "
        "poses",
        path_, ground_truth_.file);
  }
  const fs::path rendered = root.parent_path() / "groundtruth.tum";
  if (!found && fs::is_regular_file(rendered, ec)) {
    if (!ReadTumGroundTruth(rendered.string(), &ground_truth_, error)) return false;
    found = true;
  }
  has_ground_truth_ = found;
  return true;
}

bool DatasetReader::OpenKitti(const std::string& folder, std::string* error) {
  format_ = DatasetFormat::kKitti;
  const fs::path root(folder);
  const std::string times = (root / "times.txt").string();
  std::ifstream in(times);
  if (!in) return SetError(error, times + ": cannot open the file for reading.");
  std::string line;
  int number = 0;
  int index = 0;
  while (std::getline(in, line)) {
    ++number;
    const std::string_view text = Trim(line);
    if (text.empty()) continue;
    double seconds = 0.0;
    std::istringstream value{std::string(text)};
    std::string extra;
    if (!(value >> seconds) || (value >> extra) || !std::isfinite(seconds)) {
      return SetError(error, times + ": line " + std::to_string(number) +
                                 ": expected a time in seconds, got \"" + std::string(text) +
                                 "\".");
    }
    char name[32];
    std::snprintf(name, sizeof(name), "%06d.png", index++);
    DatasetFrame frame;
    frame.time_ns = std::llround(seconds * 1e9);
    listed_times_ns_.push_back(frame.time_ns);
    frame.left_path = (root / "image_0" / name).string();
    frame.right_path = (root / "image_1" / name).string();
    std::error_code ec;
    if (!fs::is_regular_file(frame.left_path, ec) || !fs::is_regular_file(frame.right_path, ec)) {
      if (++skipped_missing_ <= kMissingWarningsNamed) {
        spdlog::warn("{}/{{image_0,image_1}}/{}: listed in times.txt but missing on disk; skipped",
                     folder, name);
      }
      continue;
    }
    frames_.push_back(std::move(frame));
  }
  const fs::path calib = root / "calib.txt";
  if (fs::is_regular_file(calib)) {
    // Size filled in once the first image is read (Open).
    if (!ReadKittiCalib(calib.string(), 1, 1, &calibration_, error)) return false;
    has_calibration_ = true;
  } else {
    spdlog::warn("{}: no calib.txt; the dataset has no calibration", folder);
  }
  // The odometry devkit's layout: dataset/sequences/XX/ and dataset/poses/XX.txt (sequences
  // 00-10 only), the left camera's poses.
  fs::path sequence = root;
  if (sequence.filename().empty()) sequence = sequence.parent_path();
  const fs::path poses =
      sequence.parent_path().parent_path() / "poses" / (sequence.filename().string() + ".txt");
  std::error_code ec;
  if (fs::is_regular_file(poses, ec)) {
    if (!ReadKittiPoses(poses.string(), listed_times_ns_, &ground_truth_, error)) return false;
    has_ground_truth_ = true;
  }
  return true;
}

bool DatasetReader::OpenSurvey(const std::string& folder, std::string* error) {
  format_ = DatasetFormat::kSurvey;
  const fs::path root(folder);
  std::error_code ec;
  // <t_ns>.png in images/left; anything else there (a .tmp of an interrupted write) is not a
  // saved pair.
  for (const auto& entry : fs::directory_iterator(root / "images" / "left", ec)) {
    if (entry.path().extension() != ".png") continue;
    const std::string stem = entry.path().stem().string();
    int64_t t_ns = 0;
    const auto parsed = std::from_chars(stem.data(), stem.data() + stem.size(), t_ns);
    if (parsed.ec != std::errc() || parsed.ptr != stem.data() + stem.size()) continue;
    DatasetFrame frame;
    frame.time_ns = t_ns;
    frame.left_path = entry.path().string();
    frame.right_path = (root / "images" / "right" / entry.path().filename()).string();
    if (!fs::is_regular_file(frame.right_path, ec)) {
      ++skipped_unpaired_;
      continue;
    }
    frames_.push_back(std::move(frame));
  }
  if (ec) {
    return SetError(error, (root / "images" / "left").string() + ": cannot list the folder (" +
                               ec.message() + ").");
  }
  std::sort(frames_.begin(), frames_.end(),
            [](const DatasetFrame& a, const DatasetFrame& b) { return a.time_ns < b.time_ns; });
  if (!ReadRigYaml((root / "calibration.yaml").string(), &calibration_, error)) return false;
  has_calibration_ = true;
  return true;
}

bool DatasetReader::ReadFile(const std::string& file, cv::Mat* image, ImageScratch* scratch,
                             std::string* error) const {
  // POSIX reads into a buffer that only grows: no stream buffer allocated per file.
  const int fd = ::open(file.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return SetError(error, file + ": cannot open the image.");
  struct stat st {};
  size_t size = 0;
  bool read_ok = ::fstat(fd, &st) == 0 && st.st_size > 0;
  if (read_ok) {
    size = static_cast<size_t>(st.st_size);
    if (scratch->bytes.size() < size) scratch->bytes.resize(size);
    for (size_t done = 0; done < size;) {
      const ssize_t n = ::read(fd, scratch->bytes.data() + done, size - done);
      if (n <= 0) {
        if (n < 0 && errno == EINTR) continue;
        read_ok = false;
        break;
      }
      done += static_cast<size_t>(n);
    }
  }
  ::close(fd);
  if (!read_ok) return SetError(error, file + ": cannot read the image.");
  const uint8_t* bytes = scratch->bytes.data();

  const int type = BytesPerPixel(pixel_format_) == 1 ? CV_8UC1 : CV_8UC3;
  const bool fits = image->rows == height_ && image->cols == width_ && image->type() == type;
  auto wrong_size = [&](int cols, int rows, int channels) {
    return SetError(error, file + ": the image is " + std::to_string(cols) + "x" +
                               std::to_string(rows) + " with " + std::to_string(channels) +
                               " channels, expected the first pair's " + std::to_string(width_) +
                               "x" + std::to_string(height_) + " " +
                               std::string(PixelFormatName(pixel_format_)) + ".");
  };
  PngHeader png;
  if (ReadPngHeader(bytes, size, &png) && png.bit_depth == 8 &&
      (png.color_type == 0 || png.color_type == 2) && png.interlace == 0) {
    const int channels = png.color_type == 0 ? 1 : 3;
    if (png.width != width_ || png.height != height_ || (channels == 1) != (type == CV_8UC1)) {
      return wrong_size(png.width, png.height, channels);
    }
    std::string why;
    switch (scratch->png.Decode(bytes, size, image, &why)) {
      case PngDecoder::Result::kOk:
        return true;
      case PngDecoder::Result::kCorrupt:
        return SetError(error, file + ": cannot decode the image (" + why + ").");
      case PngDecoder::Result::kUnsupported:
        break;  // e.g. a tRNS chunk: OpenCV's job
    }
  }
  const cv::Mat encoded(1, static_cast<int>(size), CV_8UC1, scratch->bytes.data());
  if (fits && ReadPngHeader(bytes, size, &png) && png.width == width_ && png.height == height_) {
    // Decode in place. OpenCV leaves `image` untouched when it cannot read the header, which
    // ReadPngHeader has ruled out, and releases it when the pixel data is corrupt.
    uint8_t* const before = image->data;
    cv::imdecode(encoded, cv::IMREAD_UNCHANGED, image);
    if (image->empty()) return SetError(error, file + ": cannot decode the image.");
    if (image->data != before) {  // e.g. colour in a grey dataset
      return wrong_size(image->cols, image->rows, image->channels());
    }
    return true;
  }
  const cv::Mat decoded = cv::imdecode(encoded, cv::IMREAD_UNCHANGED);
  if (decoded.empty()) return SetError(error, file + ": cannot decode the image.");
  if (decoded.rows != height_ || decoded.cols != width_ || decoded.type() != type) {
    return wrong_size(decoded.cols, decoded.rows, decoded.channels());
  }
  if (fits) {
    decoded.copyTo(*image);  // same size and type: into the caller's pixels
  } else {
    *image = decoded;
  }
  return true;
}

bool DatasetReader::ReadImage(size_t index, int camera, cv::Mat* image, ImageScratch* scratch,
                              std::string* error) const {
  if (index >= frames_.size()) {
    return SetError(error, path_ + ": pair " + std::to_string(index) + " is past the end (" +
                               std::to_string(frames_.size()) + " pairs).");
  }
  return ReadFile(camera == 0 ? frames_[index].left_path : frames_[index].right_path, image,
                  scratch, error);
}

bool DatasetReader::Read(size_t index, cv::Mat* left, cv::Mat* right, ImageScratch* scratch,
                         std::string* error) const {
  return ReadImage(index, 0, left, scratch, error) && ReadImage(index, 1, right, scratch, error);
}

}  // namespace fathom
