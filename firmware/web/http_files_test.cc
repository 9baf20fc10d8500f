// Tests of static-path resolution (traversal rejected), MIME types, survey list and tar stream.
#include "firmware/web/http_files.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdlib>
#include <fstream>

namespace fathom::web {
namespace {
namespace fs = std::filesystem;

class HttpFilesTest : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = fs::temp_directory_path() / ("fathom_http_files_" + std::to_string(::getpid()));
    fs::remove_all(root_);
    fs::create_directories(root_ / "www" / "js");
    fs::create_directories(root_ / "secret");
    Write(root_ / "www" / "index.html", "<html></html>");
    Write(root_ / "www" / "js" / "main.js", "console.log(1)");
    Write(root_ / "www" / ".env", "x");
    Write(root_ / "secret" / "key", "k");
    fs::create_symlink(root_ / "secret", root_ / "www" / "escape");
  }
  void TearDown() override { fs::remove_all(root_); }
  static void Write(const fs::path& p, const std::string& s) { std::ofstream(p) << s; }
  fs::path root_;
};

TEST_F(HttpFilesTest, ResolvesOrdinaryPaths) {
  fs::path p;
  std::string error;
  ASSERT_TRUE(ResolveStaticPath(root_ / "www", "/", &p, &error)) << error;
  EXPECT_EQ(p.filename(), "index.html");
  ASSERT_TRUE(ResolveStaticPath(root_ / "www", "/js/main.js?v=3", &p, &error)) << error;
  EXPECT_EQ(p, fs::canonical(root_ / "www" / "js" / "main.js"));
  ASSERT_TRUE(ResolveStaticPath(root_ / "www", "/js/%6Dain.js", &p, &error)) << error;
  EXPECT_EQ(p.filename(), "main.js");
}

TEST_F(HttpFilesTest, RejectsTraversal) {
  const char* bad[] = {"/../secret/key",
                       "/js/../../secret/key",
                       "/%2e%2e/secret/key",
                       "/..%2fsecret/key",
                       "/escape/key",
                       "/.env",
                       "/js/..\\..\\secret",
                       "/a%00b",
                       "relative",
                       "/%zz",
                       "/js/%2E%2E/%2E%2E/secret/key"};
  for (const char* target : bad) {
    fs::path p;
    std::string error;
    EXPECT_FALSE(ResolveStaticPath(root_ / "www", target, &p, &error)) << target << " -> " << p;
    EXPECT_FALSE(error.empty());
  }
}

TEST(HttpFilesMimeTest, KnowsTheViewerTypes) {
  EXPECT_STREQ(MimeType("a/index.html"), "text/html; charset=utf-8");
  EXPECT_STREQ(MimeType("main.JS"), "text/javascript; charset=utf-8");
  EXPECT_STREQ(MimeType("manifest.webmanifest"), "application/manifest+json");
  EXPECT_STREQ(MimeType("icon.svg"), "image/svg+xml");
  EXPECT_STREQ(MimeType("x.bin"), "application/octet-stream");
}

TEST(HttpFilesNameTest, SurveyNames) {
  EXPECT_TRUE(ValidSurveyName("survey-20240501-101500"));
  EXPECT_FALSE(ValidSurveyName(".."));
  EXPECT_FALSE(ValidSurveyName("a/b"));
  EXPECT_FALSE(ValidSurveyName(""));
  EXPECT_FALSE(ValidSurveyName(".hidden"));
}

TEST_F(HttpFilesTest, SurveyListAndTarThatTarReads) {
  const fs::path surveys = root_ / "surveys";
  fs::create_directories(surveys / "s1" / "images");
  Write(surveys / "s1" / "survey.json", "{\"name\":\"s1\"}");
  std::string big(70000, 'x');
  big[69999] = 'y';
  Write(surveys / "s1" / "images" / "000001_left.png", big);
  Write(surveys / "s1" / "images" / "empty.txt", "");
  fs::create_directories(surveys / "..bad");
  const nlohmann::json list = ListSurveys(surveys);
  ASSERT_EQ(list["surveys"].size(), 1u);
  EXPECT_EQ(list["surveys"][0]["name"], "s1");
  EXPECT_EQ(list["surveys"][0]["files"], 3);
  EXPECT_EQ(list["surveys"][0]["bytes"], 70000 + 13);

  TarStream tar;
  std::string error;
  Write(surveys / "s1" / "images" / "000002_left.png.tmp", "being written");
  Write(surveys / "s1" / ".reserve", std::string(1000, '\0'));
  // A closed survey's own SHA256SUMS is replaced by the stream's (one entry of that name).
  Write(surveys / "s1" / "SHA256SUMS", "stale\n");
  ASSERT_TRUE(tar.Open(surveys / "s1", "s1", &error)) << error;
  EXPECT_EQ(tar.files(), 4u) << "three files and SHA256SUMS; the writer's temporary ones left out";
  EXPECT_EQ(tar.TotalBytes() % 512, 0u);
  // Grow one file after Open: the archive keeps the listed size.
  Write(surveys / "s1" / "survey.json", "{\"name\":\"s1\",\"grown\":true}");
  std::string archive;
  std::vector<uint8_t> buffer(10000);  // not a multiple of 512 on purpose
  while (std::size_t n = tar.Read(buffer)) archive.append(buffer.begin(), buffer.begin() + n);
  EXPECT_TRUE(tar.Done());
  EXPECT_EQ(archive.size(), tar.TotalBytes());
  const fs::path tar_path = root_ / "s1.tar";
  std::ofstream(tar_path, std::ios::binary) << archive;
  const fs::path out = root_ / "extract";
  fs::create_directories(out);
  const std::string cmd = "tar -xf " + tar_path.string() + " -C " + out.string();
  ASSERT_EQ(std::system(cmd.c_str()), 0);
  std::ifstream in(out / "s1" / "images" / "000001_left.png", std::ios::binary);
  std::string back((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_EQ(back, big);
  std::ifstream js(out / "s1" / "survey.json");
  std::string json((std::istreambuf_iterator<char>(js)), std::istreambuf_iterator<char>());
  EXPECT_EQ(json, std::string("{\"name\":\"s1\",\"grown\":true}").substr(0, 13));
  EXPECT_TRUE(fs::exists(out / "s1" / "images" / "empty.txt"));
  EXPECT_FALSE(fs::exists(out / "s1" / ".reserve"));
  // The checksums, checked by coreutils' sha256sum against the extracted files.
  const std::string check = "cd " + (out / "s1").string() + " && sha256sum --quiet -c SHA256SUMS";
  EXPECT_EQ(std::system(check.c_str()), 0);
}

// A file that shrinks or vanishes while it is sent is never zero-padded: the stream fails,
// naming it, and stops short.
TEST_F(HttpFilesTest, TarFailsInsteadOfSendingZeros) {
  const fs::path s2 = root_ / "surveys" / "s2";
  fs::create_directories(s2);
  Write(s2 / "a.csv", std::string(5000, 'a'));
  Write(s2 / "b.csv", std::string(5000, 'b'));
  TarStream tar;
  std::string error;
  ASSERT_TRUE(tar.Open(s2, "s2", &error)) << error;
  Write(s2 / "b.csv", std::string(100, 'b'));  // shrank after Open
  std::vector<uint8_t> buffer(4096);
  uint64_t sent = 0;
  while (std::size_t n = tar.Read(buffer)) sent += n;
  EXPECT_TRUE(tar.failed());
  EXPECT_FALSE(tar.Done());
  EXPECT_LT(sent, tar.TotalBytes());
  EXPECT_NE(tar.failure().find("b.csv: shrank"), std::string::npos) << tar.failure();
  // A symlink in a survey folder is refused at Open, named.
  fs::create_symlink("/etc/passwd", s2 / "link");
  TarStream other;
  EXPECT_FALSE(other.Open(s2, "s2", &error));
  EXPECT_EQ(error, "survey folder " + s2.string() + ": link is not a regular file");
}

}  // namespace
}  // namespace fathom::web
