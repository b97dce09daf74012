//! `sitetwin token create|list|revoke`: manage API tokens directly in the database (works while the
//! server runs; the server checks tokens on every request).

use super::CliError;
use super::serve::StorageArgs;
use crate::config::ServerConfig;
use crate::storage::Db;
use crate::storage::tokens::{self, Role};
use crate::timestamps::rfc3339;

/// Flags of `sitetwin token`.
#[derive(Debug, clap::Args)]
pub struct TokenArgs {
    #[command(subcommand)]
    action: TokenAction,
    #[command(flatten)]
    storage: StorageArgs,
}

#[derive(Debug, clap::Subcommand)]
enum TokenAction {
    /// Create a token and print its secret (shown once).
    Create {
        /// viewer, ingest or admin.
        #[arg(long)]
        role: String,
        /// A label to recognise it by.
        #[arg(long)]
        name: Option<String>,
    },
    /// List tokens (never their secrets).
    List,
    /// Revoke a token by id.
    Revoke {
        /// The token's id (from `token list`).
        id: String,
    },
}

/// Runs `sitetwin token …`.
pub fn run(args: &TokenArgs) -> Result<(), CliError> {
    let mut config = ServerConfig::new(&args.storage.data_dir);
    config.database_url = args.storage.database_url.clone();
    super::serve::runtime()?.block_on(async {
        if config.database_url.is_none() {
            std::fs::create_dir_all(&config.data_dir)
                .map_err(|e| CliError::BadInput(format!("cannot use data directory {}: {e}", config.data_dir.display())))?;
        }
        let db = Db::connect(&config.effective_database_url()).await.map_err(|e| CliError::BadInput(e.to_string()))?;
        let result = action(&db, &args.action).await;
        db.close().await;
        result
    })
}

async fn action(db: &Db, action: &TokenAction) -> Result<(), CliError> {
    let failed = |e: crate::storage::StorageError| CliError::Failed(e.to_string());
    match action {
        TokenAction::Create { role, name } => {
            let role = Role::parse(role).ok_or_else(|| CliError::BadInput(format!("--role must be viewer, ingest or admin, not `{role}`")))?;
            let (row, secret) = tokens::create(db, role, name.as_deref()).await.map_err(failed)?;
            eprintln!("created token {} ({}); the secret below is shown only now:", row.id, role.as_str());
            println!("{secret}");
        }
        TokenAction::List => {
            println!("{:<22} {:<7} {:<28} {:<28} name", "id", "role", "created", "revoked");
            for t in tokens::list(db).await.map_err(failed)? {
                println!(
                    "{:<22} {:<7} {:<28} {:<28} {}",
                    t.id,
                    t.role.as_str(),
                    rfc3339(t.created_us),
                    t.revoked_us.map(rfc3339).unwrap_or_else(|| "-".into()),
                    t.name.unwrap_or_default()
                );
            }
        }
        TokenAction::Revoke { id } => {
            if !tokens::revoke(db, id).await.map_err(failed)? {
                return Err(CliError::BadInput(format!("no token with id `{id}` (see `sitetwin token list`)")));
            }
            eprintln!("revoked {id}");
        }
    }
    Ok(())
}
