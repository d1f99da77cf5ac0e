// A writer killed with SIGKILL at random moments while appending keyframes leaves a model that
// opens with every keyframe it reported committed (power loss proper is tested later, under QEMU).
#include <gtest/gtest.h>

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <random>
#include <thread>

#include "algo/model/model_store.h"
#include "tests/unit/model/model_test_support.h"

namespace diminish {
namespace {

struct KilledRun {
  bool opened = false;           // the writer had opened the model
  int64_t last_reported_id = 0;  // 0: none reported
  int reported = 0;
};

// Starts the writer and kills it with SIGKILL `delay` after it has opened the model (or after
// it started, when `from_start`: then the kill may land inside open(), even mid-rollback).
KilledRun runAndKill(const std::string& model, int first_index, std::chrono::milliseconds delay, bool from_start) {
  const std::string index = std::to_string(first_index);  // before fork: the child only execs
  int out[2];
  if (pipe(out) != 0) throw std::runtime_error("pipe failed");
  const pid_t child = fork();
  if (child < 0) throw std::runtime_error("fork failed");
  if (child == 0) {
    dup2(out[1], STDOUT_FILENO);
    close(out[0]);
    close(out[1]);
    execl(DIMINISH_KILL_WRITER, DIMINISH_KILL_WRITER, model.c_str(), index.c_str(), static_cast<char*>(nullptr));
    _exit(127);
  }
  close(out[1]);
  KilledRun run;
  std::string pending;
  auto consume = [&](bool until_eof) {
    char buffer[256];
    for (;;) {
      pollfd p{out[0], POLLIN, 0};
      if (!until_eof && poll(&p, 1, 0) <= 0) return;
      const ssize_t n = read(out[0], buffer, sizeof buffer);
      if (n <= 0) return;
      pending.append(buffer, size_t(n));
      size_t end;
      while ((end = pending.find('\n')) != std::string::npos) {
        const std::string line = pending.substr(0, end);
        pending.erase(0, end + 1);
        if (line == "open") {
          run.opened = true;
          continue;
        }
        run.last_reported_id = std::stoll(line);
        ++run.reported;
      }
    }
  };
  const auto started = std::chrono::steady_clock::now();
  if (!from_start) {
    // Loading the libraries and validating the model take a while; the clock starts after.
    while (!run.opened && std::chrono::steady_clock::now() - started < std::chrono::seconds(10)) {
      consume(false);
      std::this_thread::sleep_for(std::chrono::microseconds(200));
    }
    if (!run.opened) {
      kill(child, SIGKILL);
      waitpid(child, nullptr, 0);
      close(out[0]);
      throw std::runtime_error("the writer did not open the model within 10 s");
    }
  }
  const auto deadline = std::chrono::steady_clock::now() + delay;
  while (std::chrono::steady_clock::now() < deadline) {
    consume(false);
    std::this_thread::sleep_for(std::chrono::microseconds(200));
  }
  kill(child, SIGKILL);
  int status = 0;
  waitpid(child, &status, 0);
  consume(true);  // lines written before the kill are still in the pipe
  close(out[0]);
  if (!(WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL))
    throw std::runtime_error("the writer ended by itself (status " + std::to_string(status) + ")");
  return run;
}

TEST(ModelKill, SigkillMidAppendKeepsEveryCommittedKeyframe) {
  test::TempDir dir;
  std::mt19937 random(2024);
  std::uniform_int_distribution<int> delay_ms(0, 150);
  int kills = 0, hot_journals_seen = 0, unreported_commits = 0, reported_total = 0;
  for (int file = 0; file < 5; ++file) {
    const std::string path = dir.file("capture" + std::to_string(file) + ".dimodel");
    ModelStore::create(path, test::sampleMetadata());
    int64_t committed = 0;  // keyframes known to be committed so far in this file
    for (int round = 0; round < 8; ++round, ++kills) {
      // Every fourth kill counts from the start, so some land while the writer opens the model.
      const bool from_start = round % 4 == 3;
      const KilledRun run = runAndKill(path, int(committed), std::chrono::milliseconds(delay_ms(random) * (from_start ? 2 : 1)),
                                       from_start);
      if (run.reported > 0) committed = run.last_reported_id;

      // A read-only open either sees a consistent model or names the interrupted transaction.
      OpenOptions read_only;
      read_only.read_only = true;
      try {
        const ModelStore peek = ModelStore::open(path, read_only);
        EXPECT_GE(peek.keyframeCount(), committed);
      } catch (const ModelError& e) {
        EXPECT_NE(std::string(e.what()).find("mid-transaction"), std::string::npos) << e.what();
        ++hot_journals_seen;
      }

      // Opening writable rolls the interrupted transaction back; every committed keyframe is
      // there, at most one more (committed, killed before it was reported), and all decode.
      const ModelStore store = ModelStore::open(path);
      const std::vector<KeyframeRecord> records = store.keyframeRecords();
      ASSERT_GE(int64_t(records.size()), committed) << "file " << file << " round " << round;
      ASSERT_LE(int64_t(records.size()), committed + 1) << "file " << file << " round " << round;
      for (size_t i = 0; i < records.size(); ++i) {
        ASSERT_EQ(records[i].id, int64_t(i) + 1);
        const Keyframe keyframe = store.readKeyframe(records[i].id);
        ASSERT_EQ(keyframe.image.cols, 160);
      }
      EXPECT_TRUE(store.integrityCheck().empty());
      if (int64_t(records.size()) > committed) ++unreported_commits;
      reported_total += run.reported;
      committed = int64_t(records.size());
    }
  }
  EXPECT_EQ(kills, 40);
  // Not asserted (timing decides), but useful when reading the log.
  std::printf("[ info ] %d kills, %d keyframes reported committed, %d committed but killed before reporting, %d left a "
              "journal that a read-only open refused\n",
              kills, reported_total, unreported_commits, hot_journals_seen);
}

}  // namespace
}  // namespace diminish
