// Fuzz harness: the dataset reader (drivers/camera/replay/dataset_reader.h). The input is the
// text files of a dataset folder, as parts (fuzz_support.h); the first byte picks the layout:
//   EuRoC:  mav0/cam0/data.csv, mav0/cam1/data.csv, mav0/cam0/sensor.yaml,
//           mav0/cam1/sensor.yaml, render.yaml, groundtruth.tum
//   KITTI:  times.txt, calib.txt
//   survey: calibration.yaml, images.csv
// with two tiny PNGs in place for the image names the fuzzer is most likely to write
// (data/1.png, 000000.png, 1.png), so rows can pair and the first image is read.
#include "drivers/camera/replay/dataset_reader.h"
#include "tests/fuzz/fuzz_support.h"

#include <opencv2/imgcodecs.hpp>

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>

namespace {
namespace fs = std::filesystem;

// A 2x2 grey PNG, encoded once by OpenCV.
const std::string& TinyPng() {
  static const std::string png = [] {
    std::vector<uchar> bytes;
    cv::imencode(".png", cv::Mat(2, 2, CV_8UC1, cv::Scalar(128)), bytes);
    return std::string(bytes.begin(), bytes.end());
  }();
  return png;
}

void Put(const fs::path& root, const char* name, const std::vector<std::string_view>& parts,
         size_t i) {
  if (i < parts.size()) fathom::fuzz::WriteWhole(root / name, parts[i]);
}
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  const std::string_view text(reinterpret_cast<const char*>(data + 1), size - 1);
  const fs::path root = fathom::fuzz::ScratchDir() / "dataset";
  std::error_code ec;
  fs::remove_all(root, ec);
  const int layout = data[0] % 3;
  if (layout == 0) {
    const auto parts = fathom::fuzz::SplitParts(text, 6);
    Put(root, "mav0/cam0/data.csv", parts, 0);
    Put(root, "mav0/cam1/data.csv", parts, 1);
    Put(root, "mav0/cam0/sensor.yaml", parts, 2);
    Put(root, "mav0/cam1/sensor.yaml", parts, 3);
    Put(root, "render.yaml", parts, 4);
    Put(root, "groundtruth.tum", parts, 5);
    for (const char* cam : {"cam0", "cam1"}) {
      fathom::fuzz::WriteWhole(root / "mav0" / cam / "data" / "1.png", TinyPng());
    }
  } else if (layout == 1) {
    const auto parts = fathom::fuzz::SplitParts(text, 2);
    Put(root, "times.txt", parts, 0);
    Put(root, "calib.txt", parts, 1);
    for (const char* cam : {"image_0", "image_1"}) {
      fathom::fuzz::WriteWhole(root / cam / "000000.png", TinyPng());
    }
  } else {
    const auto parts = fathom::fuzz::SplitParts(text, 2);
    Put(root, "calibration.yaml", parts, 0);
    Put(root, "images.csv", parts, 1);
    for (const char* cam : {"left", "right"}) {
      fathom::fuzz::WriteWhole(root / "images" / cam / "1.png", TinyPng());
    }
  }
  fathom::DatasetReader reader;
  std::string error;
  if (reader.Open(root.string(), &error)) {
    fathom::DatasetReader::ImageScratch scratch;
    cv::Mat left, right;
    reader.Read(0, &left, &right, &scratch, &error);
  } else if (error.empty()) {
    __builtin_trap();
  }
  return 0;
}
