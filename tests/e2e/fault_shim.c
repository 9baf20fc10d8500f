/* fathom-fault-shim: an LD_PRELOAD library for the fault suite (tests/e2e/fathomd_faults_long_test.cc).
 * It wraps the calls through which fathomd's survey writer reaches the card, for files whose
 * path contains FATHOM_SHIM_DIR (unset: the shim does nothing):
 *   FATHOM_SHIM_WRITE_DELAY_MS=n  write() and pwrite() sleep n ms first: an SD card slowed to a
 *                                 crawl (a writer that sleeps);
 *   FATHOM_SHIM_JOURNAL=FILE      after every fsync()/fdatasync() that succeeded, appends
 *                                 "sync <size> <path>", and after every rename() that succeeded
 *                                 "rename <from>\t<to>", one line each, O_APPEND, to FILE. After the
 *                                 process is killed, the test rolls each file back to its last
 *                                 synced size (and removes files never synced): power lost at
 *                                 that moment, everything not yet fsynced dropped.
 * Any thread may call these; each line is one write() on an O_APPEND descriptor. */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <fcntl.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

static int journal_fd = -2;

static const char* ShimDir(void) {
  const char* d = getenv("FATHOM_SHIM_DIR");
  return d && *d ? d : NULL;
}

/* The path of `fd` when it lies under FATHOM_SHIM_DIR, else 0. */
static int WatchedPath(int fd, char* path, size_t size) {
  const char* dir = ShimDir();
  if (!dir) return 0;
  char link[64];
  snprintf(link, sizeof(link), "/proc/self/fd/%d", fd);
  const ssize_t n = readlink(link, path, size - 1);
  if (n <= 0) return 0;
  path[n] = '\0';
  return strstr(path, dir) != NULL;
}

static void Journal(const char* line, size_t n) {
  if (journal_fd == -2) {
    const char* j = getenv("FATHOM_SHIM_JOURNAL");
    journal_fd = j && *j ? open(j, O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644) : -1;
  }
  if (journal_fd >= 0) (void)!write(journal_fd, line, n);
}

static void SlowDown(int fd) {
  const char* ms = getenv("FATHOM_SHIM_WRITE_DELAY_MS");
  char path[PATH_MAX];
  if (!ms || !WatchedPath(fd, path, sizeof(path))) return;
  const long v = atol(ms);
  struct timespec t = {v / 1000, (v % 1000) * 1000000L};
  nanosleep(&t, NULL);
}

static void JournalSync(int fd) {
  char path[PATH_MAX];
  struct stat st;
  if (!WatchedPath(fd, path, sizeof(path)) || fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) return;
  char line[PATH_MAX + 64];
  const int n = snprintf(line, sizeof(line), "sync %lld %s\n", (long long)st.st_size, path);
  if (n > 0 && (size_t)n < sizeof(line)) Journal(line, (size_t)n);
}

ssize_t write(int fd, const void* buf, size_t count) {
  static ssize_t (*real)(int, const void*, size_t);
  if (!real) real = (ssize_t(*)(int, const void*, size_t))dlsym(RTLD_NEXT, "write");
  if (fd != journal_fd) SlowDown(fd);
  return real(fd, buf, count);
}

ssize_t pwrite(int fd, const void* buf, size_t count, off_t offset) {
  static ssize_t (*real)(int, const void*, size_t, off_t);
  if (!real) real = (ssize_t(*)(int, const void*, size_t, off_t))dlsym(RTLD_NEXT, "pwrite");
  SlowDown(fd);
  return real(fd, buf, count, offset);
}

int fsync(int fd) {
  static int (*real)(int);
  if (!real) real = (int (*)(int))dlsym(RTLD_NEXT, "fsync");
  const int r = real(fd);
  if (r == 0) JournalSync(fd);
  return r;
}

int fdatasync(int fd) {
  static int (*real)(int);
  if (!real) real = (int (*)(int))dlsym(RTLD_NEXT, "fdatasync");
  const int r = real(fd);
  if (r == 0) JournalSync(fd);
  return r;
}

int rename(const char* from, const char* to) {
  static int (*real)(const char*, const char*);
  if (!real) real = (int (*)(const char*, const char*))dlsym(RTLD_NEXT, "rename");
  const int r = real(from, to);
  const char* dir = ShimDir();
  /* fathom renames by absolute paths (the survey folder's): both are journaled as given. */
  if (r == 0 && dir && strstr(to, dir)) {
    char line[2 * PATH_MAX + 16];
    const int n = snprintf(line, sizeof(line), "rename %s\t%s\n", from, to);
    if (n > 0 && (size_t)n < sizeof(line)) Journal(line, (size_t)n);
  }
  return r;
}
