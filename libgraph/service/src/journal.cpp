#include "atnet/service/journal.hpp"

#include <fcntl.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>

namespace atnet::service {

std::uint64_t fnv1a(std::string_view text) {
  std::uint64_t h = 14695981039346656037ull;
  for (unsigned char c : text) {
    h ^= c;
    h *= 1099511628211ull;
  }
  return h;
}

namespace {

std::string hex16(std::uint64_t h) {
  char buf[17];
  std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(h));
  return buf;
}

std::string line_of(const std::string& record) { return hex16(fnv1a(record)) + " " + record + "\n"; }

// The record of one line (without its newline), or nullopt when the hash does not match.
std::optional<std::string> record_of(const std::string& line) {
  if (line.size() < 17 || line[16] != ' ') return std::nullopt;
  std::string text = line.substr(17);
  if (line.compare(0, 16, hex16(fnv1a(text))) != 0) return std::nullopt;
  return text;
}

std::string system_error(const std::string& what, const std::string& path) {
  return path + ": " + what + ": " + std::strerror(errno);
}

Status write_all(int fd, const std::string& s, const std::string& path) {
  std::size_t done = 0;
  while (done < s.size()) {
    const ssize_t n = ::write(fd, s.data() + done, s.size() - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      return Error{system_error("cannot write", path)};
    }
    done += static_cast<std::size_t>(n);
  }
  if (::fdatasync(fd) != 0) return Error{system_error("cannot sync", path)};
  return {};
}

}  // namespace

Journal::Journal(Journal&& o) noexcept : path_(std::move(o.path_)), fd_(o.fd_) { o.fd_ = -1; }
Journal& Journal::operator=(Journal&& o) noexcept {
  if (this != &o) {
    if (fd_ >= 0) ::close(fd_);
    path_ = std::move(o.path_);
    fd_ = o.fd_;
    o.fd_ = -1;
  }
  return *this;
}
Journal::~Journal() {
  if (fd_ >= 0) ::close(fd_);
}

Expected<Journal::Opened> Journal::open(const std::string& path, const std::string& header) {
  if (header.find('\n') != std::string::npos) return Error{"a journal record is one line"};
  const int fd = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (fd < 0) return Error{system_error("cannot open the journal", path)};
  Journal j(path, fd);
  // One process per journal: a second service on the same state folder is refused.
  if (::flock(fd, LOCK_EX | LOCK_NB) != 0) {
    return Error{path + ": the journal is in use by another process (another atnet serve with "
                        "this state folder?)"};
  }
  std::string text;
  {
    char buf[1 << 16];
    for (;;) {
      const ssize_t n = ::read(fd, buf, sizeof buf);
      if (n < 0) {
        if (errno == EINTR) continue;
        return Error{system_error("cannot read the journal", path)};
      }
      if (n == 0) break;
      text.append(buf, static_cast<std::size_t>(n));
    }
  }
  std::vector<std::string> records;
  std::optional<std::string> dropped;
  off_t good_end = 0;
  std::size_t at = 0;
  int line = 0;
  while (at < text.size()) {
    ++line;
    const std::size_t nl = text.find('\n', at);
    const bool last = nl == std::string::npos || nl + 1 == text.size();
    const std::string raw = text.substr(at, nl == std::string::npos ? std::string::npos : nl - at);
    auto r = nl == std::string::npos ? std::nullopt : record_of(raw);
    if (!r) {
      if (line == 1 && nl == std::string::npos) {
        // (its creation cut short in the middle of the header: a new journal, nothing in it)
        dropped = "its header was cut short when it was created (" + std::to_string(text.size()) +
                  " bytes): started afresh";
        break;
      }
      if (!last || line == 1) {
        return Error{path + ":" + std::to_string(line) +
                     (line == 1 ? ": not an atnet journal (its first line is not a header record)"
                                : ": damaged record (its check does not match) before the end of "
                                  "the journal; the journal is left as it is")};
      }
      dropped = "line " + std::to_string(line) + " (" + std::to_string(text.size() - at) +
                " bytes, " + (nl == std::string::npos ? "no newline" : "check mismatch") +
                ") was cut short when it was written and never acknowledged: dropped";
      break;
    }
    if (line == 1) {
      if (*r != header) {
        return Error{path + ": the journal was written for " + *r + ", and this is " + header +
                     " (the map's file changed since?); move the journal away to start afresh"};
      }
    } else {
      records.push_back(std::move(*r));
    }
    at = nl + 1;
    good_end = static_cast<off_t>(at);
  }
  // (An empty file, or one cut short in its header, is a journal whose creation was
  // interrupted: a new one.)
  const bool fresh = good_end == 0;
  if (dropped && ::ftruncate(fd, good_end) != 0) return Error{system_error("cannot truncate", path)};
  if (::lseek(fd, 0, SEEK_END) < 0) return Error{system_error("cannot seek", path)};
  if (fresh) {
    if (Status s = write_all(fd, line_of(header), path); !s) return Error{s.message()};
    // The new file's name on disk too: sync its folder.
    const std::string dir = std::filesystem::path(path).parent_path().string();
    const int dfd = ::open(dir.empty() ? "." : dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
    if (dfd >= 0) {
      ::fsync(dfd);
      ::close(dfd);
    }
  }
  return Opened{std::move(j), std::move(records), std::move(dropped)};
}

Status Journal::append(const std::string& record) {
  if (record.find('\n') != std::string::npos) return Error{"a journal record is one line"};
  return write_all(fd_, line_of(record), path_);
}

}  // namespace atnet::service
