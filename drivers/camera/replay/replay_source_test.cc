// Tests of the replay backend on tiny EuRoC and KITTI folders the test writes itself.
#include "drivers/camera/replay/replay_source.h"

#include "slam/camera/rig_io.h"

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>

namespace fathom {
namespace {

namespace fs = std::filesystem;

std::string TestDir() {
  const auto* info = testing::UnitTest::GetInstance()->current_test_info();
  const fs::path dir = fs::path(testing::TempDir()) / "replay_source_test" /
                       (std::string(info->test_suite_name()) + "." + info->name());
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir.string();
}

// A 32×24 grey image whose every pixel is `value` (so a test can tell frames apart).
void WritePng(const fs::path& path, int value, int channels = 1) {
  fs::create_directories(path.parent_path());
  cv::Mat image(24, 32, channels == 1 ? CV_8UC1 : CV_8UC3, cv::Scalar::all(value));
  ASSERT_TRUE(cv::imwrite(path.string(), image)) << path;
}

constexpr int64_t kT0 = 1403636579763555584;  // a real EuRoC timestamp
constexpr int64_t kPeriod = 50'000'000;       // 20 Hz

// mav0/cam0 and cam1 with 5 rows each; cam1's row 2 is listed but missing on disk, cam1 has
// one extra row at a time cam0 lacks, and there are sensor.yaml files.
std::string WriteEuroc(const std::string& dir) {
  const fs::path mav0 = fs::path(dir) / "mav0";
  for (int k = 0; k < 2; ++k) {
    const fs::path cam = mav0 / ("cam" + std::to_string(k));
    fs::create_directories(cam / "data");
    std::ofstream csv(cam / "data.csv");
    csv << "#timestamp [ns],filename\r\n";
    for (int i = 0; i < 5; ++i) {
      const int64_t t = kT0 + i * kPeriod + (k == 1 ? 1000 : 0);  // cam1 1 us later
      csv << t << "," << t << ".png\r\n";
      if (!(k == 1 && i == 2)) WritePng(cam / "data" / (std::to_string(t) + ".png"), 10 * i + k);
    }
    if (k == 1) {
      const int64_t t = kT0 + 7 * kPeriod;
      csv << t << "," << t << ".png\n";
      WritePng(cam / "data" / (std::to_string(t) + ".png"), 99);
    }
    CameraModel camera = CameraModel::Pinhole(32, 24, 30.0, 30.0, 15.5, 11.5);
    const Rigid3d body_from_cam(Eigen::Quaterniond::Identity(),
                                Eigen::Vector3d(k == 0 ? 0.0 : 0.11, 0.0, 0.0));
    std::string error;
    EXPECT_TRUE(WriteEurocSensorYaml(camera, body_from_cam, (cam / "sensor.yaml").string(), &error))
        << error;
  }
  return dir;
}

StereoSourceOptions Options(const std::string& path) {
  StereoSourceOptions options;
  options.backend = "replay";
  options.replay_path = path;
  options.buffers_per_camera = 4;
  return options;
}

TEST(DatasetReader, EurocPairsByTimestampAndSkipsMissingFiles) {
  const std::string dir = WriteEuroc(TestDir());
  DatasetReader reader;
  std::string error;
  ASSERT_TRUE(reader.Open(dir, &error)) << error;
  EXPECT_EQ(reader.format(), DatasetFormat::kEuroc);
  ASSERT_EQ(reader.size(), 4u);  // rows 0, 1, 3, 4
  EXPECT_EQ(reader.skipped_missing(), 1);
  EXPECT_EQ(reader.skipped_unpaired(), 1);  // cam1's extra row
  EXPECT_EQ(reader.frames()[2].time_ns, kT0 + 3 * kPeriod);
  EXPECT_EQ(reader.width(), 32);
  EXPECT_EQ(reader.height(), 24);
  EXPECT_EQ(reader.pixel_format(), PixelFormat::kMono8);
  ASSERT_TRUE(reader.has_calibration());
  EXPECT_NEAR(reader.calibration().BaselineM(), 0.11, 1e-12);
  EXPECT_NEAR(reader.calibration().cam1_from_cam0.translation().x(), -0.11, 1e-12);

  // mav0 itself is accepted too.
  DatasetReader inner;
  ASSERT_TRUE(inner.Open(dir + "/mav0", &error)) << error;
  EXPECT_EQ(inner.size(), 4u);

  cv::Mat left, right;
  DatasetReader::ImageScratch scratch;
  ASSERT_TRUE(reader.Read(3, &left, &right, &scratch, &error)) << error;
  EXPECT_EQ(left.at<uint8_t>(5, 5), 40);
  EXPECT_EQ(right.at<uint8_t>(5, 5), 41);
  // Decoding into Mats of the right size reuses their pixels.
  uint8_t* const before = left.data;
  ASSERT_TRUE(reader.Read(0, &left, &right, &scratch, &error)) << error;
  EXPECT_EQ(left.data, before);
  EXPECT_EQ(left.at<uint8_t>(0, 0), 0);
}

TEST(DatasetReader, EurocWithoutCalibrationStillPlays) {
  const std::string dir = WriteEuroc(TestDir());
  fs::remove(fs::path(dir) / "mav0/cam1/sensor.yaml");
  DatasetReader reader;
  std::string error;
  ASSERT_TRUE(reader.Open(dir, &error)) << error;
  EXPECT_FALSE(reader.has_calibration());
}

TEST(DatasetReader, BadCalibrationIsAnErrorNamingTheFile) {
  const std::string dir = WriteEuroc(TestDir());
  std::ofstream(fs::path(dir) / "mav0/cam1/sensor.yaml") << "T_BS: 3\n";
  DatasetReader reader;
  std::string error;
  EXPECT_FALSE(reader.Open(dir, &error));
  EXPECT_NE(error.find("cam1/sensor.yaml: T_BS: expected a map"), std::string::npos) << error;
}

// render.yaml is YAML: a quoted value with a trailing comment is read, and a pixel_format
// nested under another key is not the folder's (a line scanner took the first
// "pixel_format:" line, nested or not, and refused the comment).
TEST(DatasetReader, RenderYamlIsReadAsYaml) {
  const std::string dir = WriteEuroc(TestDir());
  std::ofstream(fs::path(dir) / "render.yaml")
      << "# How this folder was rendered (fathom render)\n"
      << "source:\n  pixel_format: BayerGB8   # what the scene file asked for\n"
      << "pixel_format: \"BayerRG8\"   # what was written\n";
  DatasetReader reader;
  std::string error;
  ASSERT_TRUE(reader.Open(dir, &error)) << error;
  EXPECT_EQ(reader.pixel_format(), PixelFormat::kBayerRG8);
}

TEST(DatasetReader, BadRenderYamlIsAnErrorNamingTheFileAndKey) {
  const std::string dir = WriteEuroc(TestDir());
  const fs::path render = fs::path(dir) / "render.yaml";
  DatasetReader reader;
  std::string error;
  std::ofstream(render) << "pixel_format: [BayerRG8\n";
  EXPECT_FALSE(reader.Open(dir, &error));
  EXPECT_NE(error.find(render.string() + ": not valid YAML ("), std::string::npos) << error;
  std::ofstream(render) << "pixel_format: RGB8\n";
  EXPECT_FALSE(reader.Open(dir, &error));
  EXPECT_EQ(error, render.string() +
                       ": pixel_format: expected Mono8 or a Bayer 8-bit format (BayerRG8, "
                       "BayerGR8, BayerGB8, BayerBG8), got 'RGB8'.");
  std::ofstream(render) << "pixel_format: {a: 1}\n";
  EXPECT_FALSE(reader.Open(dir, &error));
  EXPECT_NE(error.find("pixel_format: expected Mono8 or a Bayer 8-bit format"), std::string::npos)
      << error;
}

TEST(DatasetReader, MalformedCsvLineIsAnErrorWithTheLineNumber) {
  const std::string dir = WriteEuroc(TestDir());
  std::ofstream(fs::path(dir) / "mav0/cam0/data.csv", std::ios::app) << "12x,frame.png\n";
  DatasetReader reader;
  std::string error;
  EXPECT_FALSE(reader.Open(dir, &error));
  EXPECT_NE(error.find("cam0/data.csv: line 7: expected \"timestamp [ns],filename\""),
            std::string::npos)
      << error;
}

TEST(DatasetReader, KittiSequence) {
  const fs::path dir = TestDir();
  std::ofstream times(dir / "times.txt");
  for (int i = 0; i < 4; ++i) {
    times << (i * 0.1) << "\n";
    if (i != 1) {  // frame 1's right image is missing
      WritePng(dir / "image_0" / ("00000" + std::to_string(i) + ".png"), 20 * i);
    }
    if (i != 1) WritePng(dir / "image_1" / ("00000" + std::to_string(i) + ".png"), 20 * i + 1);
  }
  WritePng(dir / "image_0" / "000001.png", 7);
  times.close();
  // KITTI 00's calib.txt (first two rows; P2/P3 are the colour cameras).
  std::ofstream(dir / "calib.txt")
      << "P0: 7.188560000000e+02 0.000000000000e+00 6.071928000000e+02 0.000000000000e+00 "
         "0.000000000000e+00 7.188560000000e+02 1.852157000000e+02 0.000000000000e+00 "
         "0.000000000000e+00 0.000000000000e+00 1.000000000000e+00 0.000000000000e+00\n"
         "P1: 7.188560000000e+02 0.000000000000e+00 6.071928000000e+02 -3.861448000000e+02 "
         "0.000000000000e+00 7.188560000000e+02 1.852157000000e+02 0.000000000000e+00 "
         "0.000000000000e+00 0.000000000000e+00 1.000000000000e+00 0.000000000000e+00\n";
  DatasetReader reader;
  std::string error;
  ASSERT_TRUE(reader.Open(dir.string(), &error)) << error;
  EXPECT_EQ(reader.format(), DatasetFormat::kKitti);
  ASSERT_EQ(reader.size(), 3u);
  EXPECT_EQ(reader.skipped_missing(), 1);
  EXPECT_EQ(reader.frames()[1].time_ns, 200'000'000);
  ASSERT_TRUE(reader.has_calibration());
  const RigCalibration& rig = reader.calibration();
  EXPECT_EQ(rig.cameras[0].width, 32);
  EXPECT_DOUBLE_EQ(rig.cameras[1].fx, 718.856);
  EXPECT_DOUBLE_EQ(rig.cameras[0].cy, 185.2157);
  // KITTI's 0.54 m baseline: P1[3] = −fx·b.
  EXPECT_NEAR(rig.cam1_from_cam0.translation().x(), -386.1448 / 718.856, 1e-12);
  EXPECT_NEAR(rig.BaselineM(), 0.537, 1e-3);
}

TEST(DatasetReader, KittiBadCalibLine) {
  const fs::path dir = TestDir();
  std::ofstream(dir / "times.txt") << "0.0\n";
  WritePng(dir / "image_0/000000.png", 1);
  WritePng(dir / "image_1/000000.png", 2);
  std::ofstream(dir / "calib.txt") << "P0: 1 2 3\nP1: 1 0 0 0 0 1 0 0 0 0 1 0\n";
  DatasetReader reader;
  std::string error;
  EXPECT_FALSE(reader.Open(dir.string(), &error));
  EXPECT_NE(error.find("calib.txt: line 1: P0: expected 12 numbers"), std::string::npos) << error;
}

// A survey folder as the survey writer leaves it: calibration.yaml, images/left|right/<t_ns>.png
// (written out of order here), plus what a crash can leave: a left image without its right one,
// a temporary file, and files that are not pairs.
TEST(DatasetReader, SurveyFolderPairsInTimeOrder) {
  const fs::path dir = TestDir();
  RigCalibration rig;
  rig.cameras[0] = rig.cameras[1] = CameraModel::Pinhole(32, 24, 30.0, 30.0, 15.5, 11.5);
  rig.cam1_from_cam0 = Rigid3d(Eigen::Quaterniond::Identity(), Eigen::Vector3d(-0.25, 0, 0));
  std::string error;
  ASSERT_TRUE(WriteRigYaml(rig, (dir / "calibration.yaml").string(), &error)) << error;
  const int64_t times[] = {kT0 + 3 * kPeriod, kT0, kT0 + kPeriod * 12, kT0 + 2 * kPeriod};
  for (int i = 0; i < 4; ++i) {
    const std::string name = std::to_string(times[i]) + ".png";
    WritePng(dir / "images/left" / name, 10 + i, 3);
    WritePng(dir / "images/right" / name, 20 + i, 3);
  }
  WritePng(dir / "images/left" / (std::to_string(kT0 + 20 * kPeriod) + ".png"), 5, 3);  // no right
  std::ofstream(dir / "images/left" / (std::to_string(kT0 + 21 * kPeriod) + ".png.tmp")) << "x";
  std::ofstream(dir / "images/left" / "notes.png") << "x";
  std::ofstream(dir / "images.csv") << "t_ns\n";

  DatasetReader reader;
  ASSERT_TRUE(reader.Open(dir.string(), &error)) << error;
  EXPECT_EQ(reader.format(), DatasetFormat::kSurvey);
  EXPECT_EQ(DatasetFormatName(reader.format()), "fathom survey");
  ASSERT_EQ(reader.size(), 4u);
  const int64_t expected[] = {kT0, kT0 + 2 * kPeriod, kT0 + 3 * kPeriod, kT0 + 12 * kPeriod};
  const int value[] = {11, 13, 10, 12};  // the left image's fill, by the write order above
  DatasetReader::ImageScratch scratch;
  for (size_t i = 0; i < 4; ++i) {
    EXPECT_EQ(reader.frames()[i].time_ns, expected[i]) << i;
    cv::Mat left, right;
    ASSERT_TRUE(reader.Read(i, &left, &right, &scratch, &error)) << error;
    EXPECT_EQ(left.channels(), 3);  // colour stays colour
    EXPECT_EQ(left.at<cv::Vec3b>(0, 0)[0], value[i]) << i;
    EXPECT_EQ(right.at<cv::Vec3b>(0, 0)[0], value[i] + 10) << i;
  }
  EXPECT_EQ(reader.skipped_unpaired(), 1);
  EXPECT_EQ(reader.pixel_format(), PixelFormat::kBgr8);
  ASSERT_TRUE(reader.has_calibration());
  EXPECT_NEAR(reader.calibration().cam1_from_cam0.translation().x(), -0.25, 1e-12);
  EXPECT_EQ(reader.width(), 32);

  // A survey whose calibration does not parse: the error names the file.
  std::ofstream(dir / "calibration.yaml") << "cameras: [\n";
  EXPECT_FALSE(reader.Open(dir.string(), &error));
  EXPECT_NE(error.find((dir / "calibration.yaml").string()), std::string::npos) << error;
}

// The fast PNG path (8-bit grey and colour) and the OpenCV fallback give OpenCV's pixels; a
// file of another size or layout, or a corrupt one, is an error naming the file.
TEST(DatasetReader, DecodesLikeOpenCvAndNamesBadFiles) {
  const fs::path dir = TestDir();
  std::ofstream(dir / "times.txt") << "0\n0.05\n0.1\n0.15\n0.2\n";
  cv::RNG rng(11);
  auto noise = [&](int type) {
    cv::Mat m(24, 32, type);
    rng.fill(m, cv::RNG::UNIFORM, 0, 256);
    return m;
  };
  std::vector<cv::Mat> written;
  for (int i = 0; i < 5; ++i) {
    for (const char* side : {"image_0", "image_1"}) {
      written.push_back(noise(CV_8UC3));
      fs::create_directories(dir / side);
      char name[16];
      std::snprintf(name, sizeof(name), "%06d.png", i);
      // Pair 1 at the slowest setting, pair 2 as a JPEG under a .png name (OpenCV's job).
      const std::vector<int> params = {cv::IMWRITE_PNG_COMPRESSION, i == 1 ? 9 : 1};
      ASSERT_TRUE(cv::imwrite((dir / side / name).string(), written.back(), params));
      if (i == 2) {
        std::vector<uint8_t> jpeg;
        ASSERT_TRUE(cv::imencode(".jpg", written.back(), jpeg));
        std::ofstream((dir / side / name), std::ios::binary)
            .write(reinterpret_cast<const char*>(jpeg.data()), jpeg.size());
        written.back() = cv::imread((dir / side / name).string(), cv::IMREAD_UNCHANGED);
      }
    }
  }
  // Pair 3: a grey image in a colour dataset; pair 4: a left PNG with a flipped pixel byte.
  ASSERT_TRUE(cv::imwrite((dir / "image_0/000003.png").string(), noise(CV_8UC1)));
  {
    const std::string file = (dir / "image_0/000004.png").string();
    std::ifstream in(file, std::ios::binary);
    std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    bytes[bytes.size() - 30] ^= 0x5a;
    std::ofstream(file, std::ios::binary | std::ios::trunc) << bytes;
  }
  DatasetReader reader;
  std::string error;
  ASSERT_TRUE(reader.Open(dir.string(), &error)) << error;
  EXPECT_EQ(reader.pixel_format(), PixelFormat::kBgr8);
  DatasetReader::ImageScratch scratch;
  cv::Mat left(24, 32, CV_8UC3), right(24, 32, CV_8UC3);
  uint8_t* const pixels = left.data;
  for (size_t i = 0; i < 3; ++i) {
    ASSERT_TRUE(reader.Read(i, &left, &right, &scratch, &error)) << i << ": " << error;
    EXPECT_EQ(left.data, pixels) << i;  // decoded in place
    EXPECT_EQ(cv::norm(left, written[2 * i], cv::NORM_INF), 0.0) << i;
    EXPECT_EQ(cv::norm(right, written[2 * i + 1], cv::NORM_INF), 0.0) << i;
  }
  EXPECT_FALSE(reader.Read(3, &left, &right, &scratch, &error));
  EXPECT_NE(error.find("000003.png: the image is 32x24 with 1 channels, expected"),
            std::string::npos)
      << error;
  EXPECT_FALSE(reader.ReadImage(4, 0, &left, &scratch, &error));
  EXPECT_NE(error.find("000004.png: cannot decode the image"), std::string::npos) << error;
  EXPECT_EQ(left.data, pixels);
  ASSERT_TRUE(reader.ReadImage(4, 1, &right, &scratch, &error)) << error;
  EXPECT_EQ(cv::norm(right, written[9], cv::NORM_INF), 0.0);
}

TEST(DatasetReader, NotADatasetIsAClearError) {
  const fs::path dir = TestDir();
  std::ofstream(dir / "notes.txt") << "hello\n";
  DatasetReader reader;
  std::string error;
  EXPECT_FALSE(reader.Open(dir.string(), &error));
  EXPECT_EQ(error, dir.string() +
                       ": not a dataset folder, expected an EuRoC/ASL folder (mav0/cam0/data.csv, "
                       "mav0/cam1/data.csv), a KITTI odometry sequence (image_0/, image_1/, "
                       "times.txt) or a fathom survey folder (calibration.yaml, images/left/, "
                       "images/right/).");
  EXPECT_FALSE(reader.Open((dir / "nowhere").string(), &error));
  EXPECT_EQ(error, (dir / "nowhere").string() + ": no such dataset folder.");
}

TEST(DatasetReader, EverythingMissingIsAnError) {
  const fs::path dir = TestDir();
  fs::create_directories(dir / "mav0/cam0");
  fs::create_directories(dir / "mav0/cam1");
  std::ofstream(dir / "mav0/cam0/data.csv") << "#timestamp [ns],filename\n1,1.png\n";
  std::ofstream(dir / "mav0/cam1/data.csv") << "#timestamp [ns],filename\n1,1.png\n";
  DatasetReader reader;
  std::string error;
  EXPECT_FALSE(reader.Open(dir.string(), &error));
  EXPECT_NE(error.find("no stereo pairs to replay (1 missing on disk, 0 unpaired)"),
            std::string::npos)
      << error;
}

TEST(ReplaySource, PlaysEveryPairInOrderThenEnds) {
  const std::string dir = WriteEuroc(TestDir());
  std::unique_ptr<StereoSource> source = NewReplayStereoSource();
  EXPECT_EQ(source->backend(), "replay");
  CaptureStatus status = source->Open(Options(dir));
  ASSERT_TRUE(status.ok()) << status.message;
  EXPECT_EQ(source->cameras()[0].width, 32);
  EXPECT_EQ(source->cameras()[1].transport, "replay");
  ASSERT_TRUE(source->Start().ok());
  source->SetExposure(1234.0);
  const uint64_t expected_sequence[] = {0, 1, 2, 3};
  const int expected_value[] = {0, 10, 30, 40};
  for (int i = 0; i < 4; ++i) {
    StereoFrame frame;
    status = source->NextPair(std::chrono::milliseconds(1000), &frame);
    ASSERT_TRUE(status.ok()) << status.message;
    EXPECT_EQ(frame.sequence, expected_sequence[i]);
    EXPECT_EQ(frame.format(), PixelFormat::kMono8);
    EXPECT_EQ(frame.left.row(3)[3], expected_value[i]);
    EXPECT_EQ(frame.right.row(3)[3], expected_value[i] + 1);
    EXPECT_EQ(frame.exposure_us, 1234.0);
    EXPECT_GT(frame.trigger_time_ns, kT0 - 1);
  }
  StereoFrame frame;
  EXPECT_EQ(source->NextPair(std::chrono::milliseconds(10), &frame).code,
            CaptureErrorCode::kEndOfStream);
  const CaptureCounters counters = source->Counters();
  EXPECT_EQ(counters.pairs, 4u);
  EXPECT_EQ(counters.missing, 1u);
  EXPECT_EQ(counters.dropped, 1u);
  EXPECT_EQ(counters.triggers, 5u);
}

TEST(ReplaySource, WaitsForBuffersInsteadOfDropping) {
  const std::string dir = WriteEuroc(TestDir());
  ReplayStereoSource source;
  StereoSourceOptions options = Options(dir);
  options.buffers_per_camera = 2;
  ASSERT_TRUE(source.Open(options).ok());
  ASSERT_TRUE(source.Start().ok());
  StereoFrame held[2];
  ASSERT_TRUE(source.NextPair(std::chrono::milliseconds(1000), &held[0]).ok());
  ASSERT_TRUE(source.NextPair(std::chrono::milliseconds(1000), &held[1]).ok());
  // Both buffers of each pool are held: the next call times out and loses nothing.
  StereoFrame frame;
  EXPECT_EQ(source.NextPair(std::chrono::milliseconds(5), &frame).code, CaptureErrorCode::kTimeout);
  held[0] = StereoFrame();  // release one pair
  ASSERT_TRUE(source.NextPair(std::chrono::milliseconds(1000), &frame).ok());
  EXPECT_EQ(frame.sequence, 2u);
  EXPECT_EQ(frame.left.row(0)[0], 30);
  EXPECT_EQ(held[1].left.row(0)[0], 10);  // the held pair is intact
  EXPECT_EQ(source.Counters().timeouts, 1u);
  EXPECT_EQ(source.Counters().dropped, 1u);  // only the missing file
}

TEST(ReplaySource, RealtimeWaitsForTheRecordedTime) {
  const fs::path dir = TestDir();
  // Two pairs 1000 s apart: in real time the second is not due within a short timeout.
  std::ofstream(dir / "times.txt") << "0\n1000\n";
  for (int i = 0; i < 2; ++i) {
    WritePng(dir / "image_0" / ("00000" + std::to_string(i) + ".png"), i);
    WritePng(dir / "image_1" / ("00000" + std::to_string(i) + ".png"), i);
  }
  ReplayStereoSource source;
  StereoSourceOptions options = Options(dir.string());
  options.replay_realtime = true;
  ASSERT_TRUE(source.Open(options).ok());
  ASSERT_TRUE(source.Start().ok());
  StereoFrame frame;
  ASSERT_TRUE(source.NextPair(std::chrono::milliseconds(1000), &frame).ok());
  EXPECT_EQ(source.NextPair(std::chrono::milliseconds(20), &frame).code,
            CaptureErrorCode::kTimeout);
  EXPECT_EQ(frame.sequence, 0u);  // untouched by the timeout

  // As fast as possible, the same dataset plays straight through.
  options.replay_realtime = false;
  ASSERT_TRUE(source.Open(options).ok());
  ASSERT_TRUE(source.Start().ok());
  ASSERT_TRUE(source.NextPair(std::chrono::milliseconds(1000), &frame).ok());
  ASSERT_TRUE(source.NextPair(std::chrono::milliseconds(1000), &frame).ok());
  EXPECT_EQ(frame.sequence, 1u);
}

TEST(ReplaySource, ColourImagesAndUnreadableFrames) {
  const std::string dir = WriteEuroc(TestDir());
  // A corrupt file on disk (listed, present, not an image): skipped with a warning.
  const fs::path cam0 = fs::path(dir) / "mav0/cam0/data";
  std::ofstream(cam0 / (std::to_string(kT0 + kPeriod) + ".png"), std::ios::trunc) << "garbage";
  ReplayStereoSource source;
  ASSERT_TRUE(source.Open(Options(dir)).ok());
  ASSERT_TRUE(source.Start().ok());
  StereoFrame frame;
  int pairs = 0;
  while (source.NextPair(std::chrono::milliseconds(1000), &frame).ok()) ++pairs;
  EXPECT_EQ(pairs, 3);
  EXPECT_EQ(source.Counters().missing, 2u);

  // A PNG cut short (valid header, truncated pixel data) is skipped too, and the pool buffer
  // it was decoded into is not handed out.
  const fs::path cam1 = fs::path(dir) / "mav0/cam1/data";
  const fs::path victim = cam1 / (std::to_string(kT0 + 3 * kPeriod + 1000) + ".png");
  {
    cv::Mat noise(24, 32, CV_8UC1);
    cv::randu(noise, 0, 255);
    ASSERT_TRUE(cv::imwrite(victim.string(), noise));
  }
  fs::resize_file(victim, fs::file_size(victim) / 2);
  ASSERT_TRUE(source.Open(Options(dir)).ok());
  ASSERT_TRUE(source.Start().ok());
  std::vector<uint64_t> sequences;
  while (source.NextPair(std::chrono::milliseconds(1000), &frame).ok()) {
    sequences.push_back(frame.sequence);
  }
  EXPECT_EQ(sequences, (std::vector<uint64_t>{0, 3}));  // 1: garbage, 2: truncated
  EXPECT_EQ(source.Counters().missing, 3u);

  const fs::path colour = TestDir();
  std::ofstream(colour / "times.txt") << "0\n";
  WritePng(colour / "image_0/000000.png", 50, 3);
  WritePng(colour / "image_1/000000.png", 60, 3);
  ASSERT_TRUE(source.Open(Options(colour.string())).ok());
  ASSERT_TRUE(source.Start().ok());
  ASSERT_TRUE(source.NextPair(std::chrono::milliseconds(1000), &frame).ok());
  EXPECT_EQ(frame.format(), PixelFormat::kBgr8);
  EXPECT_EQ(frame.right.row(2)[5], 60);
}

TEST(ReplaySource, OpenErrorsNameTheSetting) {
  ReplayStereoSource source;
  CaptureStatus status = source.Open(Options(""));
  EXPECT_EQ(status.code, CaptureErrorCode::kError);
  EXPECT_EQ(status.message, "cameras.replay.path: empty, expected a dataset folder to replay");
  status = source.Open(Options("/nonexistent/MH_01"));
  EXPECT_EQ(status.code, CaptureErrorCode::kError);
  EXPECT_EQ(status.message, "replay: /nonexistent/MH_01: no such dataset folder.");
  EXPECT_FALSE(source.Start().ok());
}

}  // namespace
}  // namespace fathom
