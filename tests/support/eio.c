/* An LD_PRELOAD library for tests/io_errors.rs: the read(2) family fails with EIO on files
 * whose path contains $SEISOCC_EIO_PATH, from the $SEISOCC_EIO_AFTER-th such read on (0, the
 * default: every one). A disk that returns read errors, without a disk.
 *
 * And a mapped read that fails: a file whose path contains $SEISOCC_TRUNCATE_MAPPED is
 * truncated to its 3600 header bytes at the first madvise(MADV_WILLNEED) on a map of it (when
 * the reader is about to read its traces), so that the next access past them is SIGBUS, as a
 * disk's read error on a mapped page is. */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <errno.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/types.h>
#include <sys/mman.h>
#include <sys/uio.h>
#include <unistd.h>

static atomic_long seen;

static int fails(int fd) {
    const char *pattern = getenv("SEISOCC_EIO_PATH");
    if (pattern == NULL || *pattern == '\0') return 0;
    char link[64], path[4096];
    snprintf(link, sizeof link, "/proc/self/fd/%d", fd);
    ssize_t n = readlink(link, path, sizeof path - 1);
    if (n <= 0) return 0;
    path[n] = '\0';
    if (strstr(path, pattern) == NULL) return 0;
    const char *after = getenv("SEISOCC_EIO_AFTER");
    long first = after ? atol(after) : 0;
    if (atomic_fetch_add(&seen, 1) < first) return 0;
    errno = EIO;
    return 1;
}

#define REAL(name, ret, ...) \
    static ret (*real)(__VA_ARGS__); \
    if (real == NULL) real = (ret (*)(__VA_ARGS__))dlsym(RTLD_NEXT, name)

ssize_t read(int fd, void *buf, size_t n) {
    REAL("read", ssize_t, int, void *, size_t);
    return fails(fd) ? -1 : real(fd, buf, n);
}

ssize_t pread(int fd, void *buf, size_t n, off_t at) {
    REAL("pread", ssize_t, int, void *, size_t, off_t);
    return fails(fd) ? -1 : real(fd, buf, n, at);
}

ssize_t pread64(int fd, void *buf, size_t n, off_t at) {
    REAL("pread64", ssize_t, int, void *, size_t, off_t);
    return fails(fd) ? -1 : real(fd, buf, n, at);
}

ssize_t readv(int fd, const struct iovec *iov, int count) {
    REAL("readv", ssize_t, int, const struct iovec *, int);
    return fails(fd) ? -1 : real(fd, iov, count);
}

ssize_t preadv(int fd, const struct iovec *iov, int count, off_t at) {
    REAL("preadv", ssize_t, int, const struct iovec *, int, off_t);
    return fails(fd) ? -1 : real(fd, iov, count, at);
}

ssize_t preadv64(int fd, const struct iovec *iov, int count, off_t at) {
    REAL("preadv64", ssize_t, int, const struct iovec *, int, off_t);
    return fails(fd) ? -1 : real(fd, iov, count, at);
}

#define MAPS 64
static char *map_base[MAPS];
static size_t map_len[MAPS];
static int maps;
static char map_path[4096];
static int truncated;

static void track(void *base, size_t len, int fd) {
    const char *pattern = getenv("SEISOCC_TRUNCATE_MAPPED");
    if (pattern == NULL || *pattern == '\0' || base == MAP_FAILED || fd < 0) return;
    char link[64], path[4096];
    snprintf(link, sizeof link, "/proc/self/fd/%d", fd);
    ssize_t n = readlink(link, path, sizeof path - 1);
    if (n <= 0) return;
    path[n] = '\0';
    if (strstr(path, pattern) == NULL) return;
    if (maps < MAPS) {
        map_base[maps] = base;
        map_len[maps] = len;
        maps++;
    }
    memcpy(map_path, path, (size_t)n + 1);
}

void *mmap(void *addr, size_t len, int prot, int flags, int fd, off_t off) {
    REAL("mmap", void *, void *, size_t, int, int, int, off_t);
    void *p = real(addr, len, prot, flags, fd, off);
    track(p, len, fd);
    return p;
}

void *mmap64(void *addr, size_t len, int prot, int flags, int fd, off_t off) {
    REAL("mmap64", void *, void *, size_t, int, int, int, off_t);
    void *p = real(addr, len, prot, flags, fd, off);
    track(p, len, fd);
    return p;
}

int madvise(void *addr, size_t len, int advice) {
    REAL("madvise", int, void *, size_t, int);
    char *a = addr;
    for (int i = 0; i < maps && !truncated && advice == MADV_WILLNEED; i++) {
        if (a >= map_base[i] && a < map_base[i] + map_len[i]) {
            truncated = 1;
            truncate(map_path, 3600);
        }
    }
    return real(addr, len, advice);
}
